//! Table 3's model rows: loads the stage description (a file, or the embedded
//! `deploy/stage.toml`) and attaches its analytical model ([`crate::stage`]) to a
//! [`Report`]. The one I/O call of the renderers' room, shared by `replay`, the
//! nightly report and the daemon's report endpoint.

use super::Report;

/// Adds Table 3 from the stage description at `path` (or the embedded default).
pub fn attach_stage_model(
    report: &mut Report,
    path: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    use crate::stage::{command, description};
    let (stage, source) = match path {
        Some(p) => (description::load(p)?, p.display().to_string()),
        None => (
            description::default_stage()?,
            "built-in deploy/stage.toml".to_string(),
        ),
    };
    let model = command::model_report(&stage, &source)?;
    report.attach_model(&model);
    Ok(())
}
