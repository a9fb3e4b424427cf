//! The report of a set of runs, finished the one way every shell finishes it
//! (`replay`, the nightly report, the daemon's report routes): the runs assembled
//! (workspace, partial runs), Table 3's model rows from the stage description, the
//! budgets with the instrument figures asked for, ISO 230-2 against the reference
//! asked for. The stage description and the instrument figures are read when the
//! [`Finishing`] is made, so a bad file is refused before any replay.

use crate::analysis::instruments::{self, Instruments};
use crate::assets::{Assets, AssetsError};
use crate::report::Report;
use crate::stage::description::{self, DescriptionError};
use crate::stage::Stage;
use std::path::Path;

/// How a report is finished.
#[derive(Debug, Clone)]
pub struct Finishing {
    /// Partial runs feed the workspace, Table 3 and the trends (`--allow-partial`).
    pub allow_partial: bool,
    stage: (Stage, String),
    instruments: Option<(Instruments, String)>,
    assets: Option<Assets>,
    nominal_iso_reference: bool,
}

/// A stage description or an instruments file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum FinishingError {
    /// The stage description (`--stage`, or the embedded one).
    #[error(transparent)]
    Stage(DescriptionError),
    /// The instrument figures (`--instruments`).
    #[error(transparent)]
    Instruments(instruments::InstrumentsError),
}

impl Finishing {
    /// Reads the stage description at `stage` (`None`: the embedded
    /// `deploy/stage.toml`) and the instrument figures at `instruments` (`None`: the
    /// embedded figures each run's budget already has).
    pub fn load(
        stage: Option<&Path>,
        instruments: Option<&Path>,
    ) -> Result<Finishing, FinishingError> {
        let stage = match stage {
            Some(p) => (
                super::inputs::stage(p).map_err(FinishingError::Stage)?,
                p.display().to_string(),
            ),
            None => (
                description::default_stage().map_err(FinishingError::Stage)?,
                "built-in deploy/stage.toml".to_string(),
            ),
        };
        let instruments = match instruments {
            Some(p) => Some((
                super::inputs::instruments(p).map_err(FinishingError::Instruments)?,
                p.display().to_string(),
            )),
            None => None,
        };
        Ok(Finishing {
            allow_partial: false,
            stage,
            instruments,
            assets: None,
            nominal_iso_reference: false,
        })
    }

    /// Reads the asset register at `path` (`None`: none): each run that names its
    /// instruments by serial is then budgeted with the figures of their certificates
    /// ([`Assets::figures`]), over the figures this finishing has otherwise, and
    /// carries a warning for each instrument past its due date on the run's day or
    /// not in the register.
    pub fn assets(mut self, path: Option<&Path>) -> Result<Finishing, AssetsError> {
        self.assets = match path {
            Some(p) => Some(super::inputs::assets(p)?),
            None => None,
        };
        Ok(self)
    }

    /// The same, with a register already read.
    pub fn with_assets(mut self, assets: Option<Assets>) -> Finishing {
        self.assets = assets;
        self
    }

    /// The asset register, when one was given.
    pub fn register(&self) -> Option<&Assets> {
        self.assets.as_ref()
    }

    /// The stage description and the instrument figures named by their file names
    /// alone, so that the report says the same whatever directory they were read from
    /// (a certificate's report, made again by `verify` elsewhere).
    pub fn named_by_file_name(mut self) -> Finishing {
        let name = |label: &mut String| {
            if let Some(n) = Path::new(label.as_str()).file_name() {
                *label = n.to_string_lossy().into_owned();
            }
        };
        if let Some((_, label)) = &mut self.instruments {
            name(label);
        }
        if !self.stage.1.starts_with("built-in ") {
            name(&mut self.stage.1);
        }
        self
    }

    /// Partial runs feed the report-level results too.
    pub fn allow_partial(mut self, allow: bool) -> Finishing {
        self.allow_partial = allow;
        self
    }

    /// ISO 230-2 against the stage description's analytical ratio instead of each
    /// run's least-squares slope.
    pub fn nominal_iso_reference(mut self, nominal: bool) -> Finishing {
        self.nominal_iso_reference = nominal;
        self
    }

    /// The report of `runs`, with report-level `warnings` first.
    pub fn report(
        &self,
        runs: Vec<crate::report::RunReport>,
        warnings: Vec<String>,
    ) -> Result<Report, crate::stage::command::ModelError> {
        let mut report = super::assemble(runs, warnings, self.allow_partial);
        self.finish(&mut report)?;
        Ok(report)
    }

    /// Finishes an assembled report: Table 3, the budgets, the ISO reference.
    pub fn finish(&self, report: &mut Report) -> Result<(), crate::stage::command::ModelError> {
        let (stage, source) = &self.stage;
        let model = crate::stage::command::model_report(stage, source)?;
        super::attach_model(report, &model);
        if let Some((figures, source)) = &self.instruments {
            super::budget::rebudget(report, figures, source);
        }
        if let Some(assets) = &self.assets {
            let (base, source) = match &self.instruments {
                Some((f, s)) => (f.clone(), s.as_str()),
                None => (instruments::default_instruments(), super::budget::EMBEDDED),
            };
            for run in &mut report.runs {
                super::budget::with_certificates(run, assets, &base, source);
            }
            report.workspace_uncertainty = super::budget::workspace_uncertainty(report);
        }
        if self.nominal_iso_reference {
            report.use_nominal_iso_reference();
        }
        Ok(())
    }
}
