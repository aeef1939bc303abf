//! What the crate's text asset loaders share (`.pose.ron`, `.ffd.json`): the file read
//! whole as UTF-8 and parsed, any failure an `io::Error` for the asset server to report.

use bevy::asset::io::Reader;

/// Reads `reader` to its end as UTF-8 and parses it with `parse`.
pub(crate) async fn load_text<T, E>(
    reader: &mut dyn Reader,
    parse: impl FnOnce(&str) -> Result<T, E>,
) -> std::io::Result<T>
where
    E: Into<Box<dyn std::error::Error + Send + Sync>>,
{
    let mut bytes = Vec::new();
    reader.read_to_end(&mut bytes).await?;
    let text = std::str::from_utf8(&bytes).map_err(std::io::Error::other)?;
    parse(text).map_err(std::io::Error::other)
}
