//! A twin session's set-up named against the lab's asset register (`[assets] file`):
//! the stage under test and the sensors by serial go into the recording's header;
//! with a register, a name it does not know is refused, and so is an instrument past
//! its calibration due date today, unless the request allows it (then every output of
//! the run says so, from the register's warnings at its finishing).

use super::{App, SessionError, SimSource};
use crate::assets::{InstrumentKind, Used};
use crate::source::sim::SimConfig;

/// A name the header keeps: at most 64 characters, no control character (as
/// `deploy/openapi.json` says), trimmed; blank is none.
fn name(field: &str, v: &str) -> Result<Option<String>, SessionError> {
    let t = v.trim();
    if v.chars().count() > 64 || v.chars().any(char::is_control) {
        return Err(SessionError::invalid_field(
            field,
            format!("{field} = {v:?}: at most 64 characters, none of them a control character"),
        ));
    }
    Ok((!t.is_empty()).then(|| t.to_string()))
}

impl App {
    /// Writes `src`'s stage and sensor serials into `config`'s header facts, and checks
    /// them, and the twin's DAQ, against the register when there is one.
    pub(super) fn name_set_up(
        &self,
        src: &SimSource,
        config: &mut SimConfig,
    ) -> Result<(), SessionError> {
        if let Some(stage) = &src.stage {
            if let Some(s) = name("source.stage", stage)? {
                config.session.stage_id = s;
            }
        }
        for (role, serial) in src.instruments.iter().flatten() {
            let field = format!("source.instruments.{role}");
            if *role == crate::model::Role::Aux {
                return Err(SessionError::invalid_field(
                    &field,
                    format!("{field}: an aux channel is recorded, not measured; it is named by no serial"),
                ));
            }
            if !config.daq.channels.contains(role) {
                return Err(SessionError::invalid_field(
                    &field,
                    format!("{field}: the twin's DAQ has no {role} channel"),
                ));
            }
            if let Some(s) = name(&field, serial)? {
                config.session.sensor_serials.insert(*role, s);
            }
        }
        let serials: Vec<&String> = config.session.sensor_serials.values().collect();
        if let Some((role, s)) = config
            .session
            .sensor_serials
            .iter()
            .find(|(_, s)| serials.iter().filter(|t| **t == *s).count() > 1)
        {
            return Err(SessionError::invalid_field(
                format!("source.instruments.{role}"),
                format!("source.instruments.{role}: {s:?} is named for two channels; one sensor measures one channel"),
            ));
        }
        let Some(register) = &self.assets else {
            return Ok(());
        };
        if src.stage.is_some() && register.stage(&config.session.stage_id).is_none() {
            return Err(SessionError::invalid_field(
                "source.stage",
                format!(
                    "source.stage {:?} is not in the asset register ([assets] file)",
                    config.session.stage_id
                ),
            ));
        }
        for (role, serial) in &config.session.sensor_serials {
            let field = format!("source.instruments.{role}");
            match register.instrument(serial) {
                None => {
                    return Err(SessionError::invalid_field(
                        &field,
                        format!("{field} {serial:?} is not in the asset register ([assets] file)"),
                    ))
                }
                Some(i) if i.kind != InstrumentKind::Ecl202 => {
                    return Err(SessionError::invalid_field(
                        &field,
                        format!(
                            "{field} {serial:?} is a {} in the asset register, not a sensor",
                            i.kind.as_str()
                        ),
                    ))
                }
                Some(_) => {}
            }
        }
        let used = Used {
            stage: Some(config.session.stage_id.clone()),
            daq: Some(crate::source::sim::DAQ_SERIAL.to_string()),
            sensors: config
                .session
                .sensor_serials
                .iter()
                .map(|(r, s)| (*r, s.clone()))
                .collect(),
            // Only the overdue check is asked of it here.
            unnamed: 0,
        };
        let today =
            chrono::DateTime::from_timestamp((crate::clock::now_ns() / 1_000_000_000) as i64, 0)
                .map(|t| t.date_naive())
                .unwrap_or_default();
        let overdue = register.overdue(&used, today);
        if let (Some(o), false) = (overdue.first(), src.allow_overdue) {
            return Err(SessionError::invalid_field(
                "source.allow_overdue",
                format!(
                    "{o}; today is {today}: the session is refused (source.allow_overdue: true runs it, and every output of the run then says so)"
                ),
            ));
        }
        Ok(())
    }
}

impl App {
    /// What a viewer of `e` is told first (after the session itself): each instrument
    /// it measures with past its calibration due date today, which the request allowed
    /// (a session is refused one otherwise). From the recording's header, so a stream
    /// session says it once its producer's header came.
    pub fn overdue_warnings(&self, e: &super::Entry) -> Vec<String> {
        let (Some(register), Some(header)) = (&self.assets, e.shared.snapshot().header) else {
            return Vec::new();
        };
        let today =
            chrono::DateTime::from_timestamp((crate::clock::now_ns() / 1_000_000_000) as i64, 0)
                .map(|t| t.date_naive())
                .unwrap_or_default();
        let used = crate::report::Identity::from_session(&header).used();
        register
            .overdue(&used, today)
            .iter()
            .map(|o| format!("{o}; today is {today}: this session runs with it (source.allow_overdue), and every output of the run says so"))
            .collect()
    }
}
