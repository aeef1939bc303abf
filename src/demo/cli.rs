//! Command-line flags of the ball demo.

use crate::demo::presets::Preset;

/// What the demo was asked to do.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Args {
    /// Save a screenshot here after `frames` frames, then exit.
    pub screenshot: Option<std::path::PathBuf>,
    /// Frames to render before the screenshot.
    pub frames: u32,
    /// A preset to apply at start.
    pub preset: Option<Preset>,
    /// The lattice's basis at start.
    pub basis: Option<BasisChoice>,
    /// Deform in the vertex shader (`FfdDeformOn::Gpu`) instead of on the CPU.
    pub gpu: bool,
    /// An OBJ file to open at start, as the panel's "Open OBJ" does.
    pub open: Option<std::path::PathBuf>,
    /// Draw the 3D view alone, without the panel (for pictures).
    pub no_panel: bool,
    /// Depth and motion-vector prepasses on the camera (what TAA and motion blur read):
    /// on the GPU path, the plugin's prepass shader deforms them.
    pub prepass: bool,
    /// A morph target on the ball (a squash, at weight 0.8), so both paths draw a morphed
    /// mesh: the lattice's F(X) with the morph's offsets added unbent.
    pub morph: bool,
}

/// `--basis`: the same preset under different bases, for side-by-side pictures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BasisChoice {
    /// Bernstein, 4×4×4 control points (the default).
    Bernstein,
    /// Cubic B-spline on 6×6×6 control points (at 4×4×4 it would equal Bernstein).
    BSpline,
    /// Bernstein with weight 3 on the top layer of control points.
    Nurbs,
}

/// The usage text printed for `--help` and bad flags.
pub const USAGE: &str =
    "usage: ball [--screenshot PATH] [--frames N] [--preset twist|taper|bend|bulge|paper]
            [--basis bernstein|bspline|nurbs] [--gpu] [--open FILE.obj] [--no-panel]
            [--prepass] [--morph]

  --screenshot PATH  render, save a PNG screenshot to PATH and exit
  --frames N         frames to render before the screenshot (default 90)
  --preset NAME      apply a deformation preset at start
  --basis NAME       start with Bernstein (4x4x4), cubic B-spline (6x6x6) or NURBS weights
  --gpu              deform in the vertex shader instead of on the CPU
  --open FILE.obj    open this model instead of the ball (as the panel's Open OBJ)
  --no-panel         the 3D view alone, without the panel (for pictures)
  --prepass          depth and motion-vector prepasses on the camera (as TAA needs)
  --morph            give the ball a morph target (a squash) at weight 0.8";

/// Parses flags (without the program name). `Err` carries the message to print before
/// [`USAGE`]; `--help` gives `Err` with an empty message.
pub fn parse(args: impl IntoIterator<Item = String>) -> Result<Args, String> {
    let mut out = Args {
        frames: 90,
        ..Default::default()
    };
    let mut it = args.into_iter();
    while let Some(flag) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match flag.as_str() {
            "--screenshot" => out.screenshot = Some(value("--screenshot")?.into()),
            "--frames" => {
                let v = value("--frames")?;
                out.frames =
                    v.parse().ok().filter(|n| *n > 0).ok_or_else(|| {
                        format!("--frames takes a positive whole number, not {v:?}")
                    })?;
            }
            "--preset" => {
                let v = value("--preset")?;
                out.preset =
                    Some(Preset::from_name(&v).ok_or_else(|| format!("unknown preset {v:?}"))?);
            }
            "--basis" => {
                let v = value("--basis")?;
                out.basis = Some(match v.as_str() {
                    "bernstein" => BasisChoice::Bernstein,
                    "bspline" => BasisChoice::BSpline,
                    "nurbs" => BasisChoice::Nurbs,
                    _ => return Err(format!("unknown basis {v:?}")),
                });
            }
            "--gpu" => out.gpu = true,
            "--open" => out.open = Some(value("--open")?.into()),
            "--no-panel" => out.no_panel = true,
            "--prepass" => out.prepass = true,
            "--morph" => out.morph = true,
            "-h" | "--help" => return Err(String::new()),
            other => return Err(format!("unknown flag {other:?}")),
        }
    }
    Ok(out)
}

/// The window the examples open: `title`, 1280×720 (the size of the guide's pictures and
/// of the GPU parity check's).
pub fn window(title: &str) -> bevy::window::WindowPlugin {
    bevy::window::WindowPlugin {
        primary_window: Some(bevy::window::Window {
            title: title.into(),
            resolution: bevy::window::WindowResolution::new(1280, 720),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The flags every example takes besides its own, for the last arm of its flag loop:
/// `--screenshot PATH` (the next argument) into `screenshot`, and `--help` (an empty
/// error: [`or_usage`] prints the usage); any other flag is refused.
pub fn shared_flag(
    flag: &str,
    rest: &mut impl Iterator<Item = String>,
    screenshot: &mut Option<std::path::PathBuf>,
) -> Result<(), String> {
    match flag {
        "--screenshot" => {
            *screenshot = Some(rest.next().ok_or("--screenshot needs a value")?.into());
            Ok(())
        }
        "-h" | "--help" => Err(String::new()),
        other => Err(format!("unknown flag {other:?}")),
    }
}

/// The value after flag `name`: a whole number above 0 (`--frames 60`, `--count 1000`).
pub fn positive(name: &str, value: Option<String>) -> Result<usize, String> {
    let v = value.ok_or_else(|| format!("{name} needs a value"))?;
    v.parse()
        .ok()
        .filter(|n| *n > 0)
        .ok_or_else(|| format!("{name} takes a positive whole number, not {v:?}"))
}

/// What an example's `main` does with its parsed flags: the flags, or the exit after
/// printing `usage` (`--help`, an empty message: on stdout, exit 0; a bad flag: `example:
/// message` and the usage on stderr, exit 2).
pub fn or_usage<A>(
    example: &str,
    usage: &str,
    parsed: Result<A, String>,
) -> Result<A, bevy::app::AppExit> {
    match parsed {
        Ok(a) => Ok(a),
        Err(msg) if msg.is_empty() => {
            println!("{usage}");
            Err(bevy::app::AppExit::Success)
        }
        Err(msg) => {
            eprintln!("{example}: {msg}\n{usage}");
            Err(bevy::app::AppExit::from_code(2))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Result<Args, String> {
        parse(s.split_whitespace().map(String::from))
    }

    #[test]
    fn the_automated_check_flags_parse() {
        let a = args("--screenshot out.png --frames 90 --preset twist").unwrap();
        assert_eq!(a.screenshot.unwrap().to_str(), Some("out.png"));
        assert_eq!(a.frames, 90);
        assert_eq!(a.preset, Some(Preset::Twist));
        assert_eq!(a.open, None);
        assert!(args("--no-panel").unwrap().no_panel);
        let o = args("--open models/suzanne.obj").unwrap();
        assert_eq!(o.open.unwrap().to_str(), Some("models/suzanne.obj"));
        assert!(!a.gpu);
        assert!(args("--gpu --preset twist").unwrap().gpu);
        assert!(args("--morph").unwrap().morph && !a.morph);
    }

    #[test]
    fn bad_flags_are_refused() {
        assert!(args("--preset spin").is_err());
        assert!(args("--frames -3").is_err());
        assert!(args("--frames").is_err());
        assert!(args("--fast").is_err());
        assert_eq!(
            args(""),
            Ok(Args {
                frames: 90,
                ..Default::default()
            })
        );
    }
}
