//! Applies the Lattice modifiers of a `.ffd.json` file (written by
//! `tools/blender/bevy_ffd_export.py`) as Blender does, and writes each mesh's deformed
//! vertices:
//!
//! ```text
//! cargo run --release -p ffd_core --example blender_apply -- OUT.ffd.json RESULT.json
//! ```
//!
//! RESULT.json is `{"objects": {"<mesh name>": [[x, y, z], ...]}}`: object space,
//! Blender's vertex order, at the exported frame. `--frame F` evaluates the lattices'
//! animation at frame F instead (where a lattice has one).

use std::process::ExitCode;

use ffd_core::blender::{BlenderScene, MeshVertices};

fn run(input: &str, output: &str, frame: Option<i32>) -> Result<usize, String> {
    let text = std::fs::read_to_string(input).map_err(|e| format!("{input}: {e}"))?;
    let scene = BlenderScene::from_json(&text).map_err(|e| format!("{input}: {e}"))?;
    let mut out = MeshVertices::default();
    for object in &scene.objects {
        let vertices = match frame {
            None => object.evaluate(),
            Some(f) => object.evaluate_at(f),
        }
        .map_err(|e| format!("{input}: {e}"))?;
        out.0.push((object.name.clone(), vertices));
    }
    std::fs::write(output, out.to_json()).map_err(|e| format!("{output}: {e}"))?;
    Ok(scene.objects.len())
}

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut frame = None;
    if let Some(i) = args.iter().position(|a| a == "--frame") {
        frame = args.get(i + 1).and_then(|f| f.parse().ok());
        if frame.is_none() {
            eprintln!("blender_apply: --frame needs a whole number");
            return ExitCode::from(2);
        }
        args.drain(i..i + 2);
    }
    let [input, output] = args.as_slice() else {
        eprintln!("usage: blender_apply IN.ffd.json RESULT.json [--frame F]");
        return ExitCode::from(2);
    };
    match run(input, output, frame) {
        Ok(n) => {
            println!("blender_apply: {n} object(s) written to {output}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("blender_apply: {e}");
            ExitCode::FAILURE
        }
    }
}
