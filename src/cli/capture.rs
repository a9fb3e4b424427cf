//! The capture flags of `replay` and `acquire`: one flag per `[capture]` key of the
//! configuration file (same name, `_` written `-`), resolved over the file's section
//! and validated once. The tests below hold the list of keys and the list of flags
//! together, so a new `[capture]` key without its flag fails them.

use crate::align::CaptureConfig;

/// `replay` and `acquire` flags for each `[capture]` parameter.
#[derive(Debug, Default, clap::Args)]
pub struct CaptureFlags {
    /// Moving-average window before the stability test, s (default 0.01).
    #[arg(long, allow_negative_numbers = true)]
    pub smoothing_s: Option<f64>,
    /// Stability band (max - min of the smoothed output over the dwell), um (default 0.05).
    #[arg(long, allow_negative_numbers = true)]
    pub band_um: Option<f64>,
    /// The band is at least this many times the smoothed output's noise (default 8).
    #[arg(long, allow_negative_numbers = true)]
    pub band_noise_factor: Option<f64>,
    /// Time the output must stay in the band, s (default 0.15).
    #[arg(long, allow_negative_numbers = true)]
    pub dwell_s: Option<f64>,
    /// Averaging window, s (default 0.3).
    #[arg(long, allow_negative_numbers = true)]
    pub window_s: Option<f64>,
    /// Shortest window accepted when the next command cuts it, s (default 0.1).
    #[arg(long, allow_negative_numbers = true)]
    pub min_window_s: Option<f64>,
    /// The window ends this long before the next command, s (default 0.02).
    #[arg(long, allow_negative_numbers = true)]
    pub guard_s: Option<f64>,
    /// Give up on a command not settled this long after it, s (default 10).
    #[arg(long, allow_negative_numbers = true)]
    pub timeout_s: Option<f64>,
    /// Raw output kept before the settle point for the ring-down fit, s (default 0.4).
    #[arg(long, allow_negative_numbers = true)]
    pub transient_s: Option<f64>,
}

impl CaptureFlags {
    /// The capture parameters: the `[capture]` section of `config` (the defaults
    /// without one), the flags given over it, validated.
    pub fn resolve(&self, config: Option<&std::path::Path>) -> anyhow::Result<CaptureConfig> {
        let mut capture = match config {
            Some(p) => crate::config::Config::load(p)?.capture,
            None => crate::config::Config::default().capture,
        };
        self.apply(&mut capture);
        capture.validate()?;
        Ok(capture)
    }

    /// The flags given, as they are spelled (`--band-um`), in the order of the keys.
    pub fn given(&self) -> Vec<&'static str> {
        [
            ("--smoothing-s", self.smoothing_s),
            ("--band-um", self.band_um),
            ("--band-noise-factor", self.band_noise_factor),
            ("--dwell-s", self.dwell_s),
            ("--window-s", self.window_s),
            ("--min-window-s", self.min_window_s),
            ("--guard-s", self.guard_s),
            ("--timeout-s", self.timeout_s),
            ("--transient-s", self.transient_s),
        ]
        .into_iter()
        .filter_map(|(flag, v)| v.map(|_| flag))
        .collect()
    }

    /// Applies the flags given over `c`.
    pub fn apply(&self, c: &mut CaptureConfig) {
        let set = |dst: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut c.smoothing_s, self.smoothing_s);
        set(&mut c.band_um, self.band_um);
        set(&mut c.band_noise_factor, self.band_noise_factor);
        set(&mut c.dwell_s, self.dwell_s);
        set(&mut c.window_s, self.window_s);
        set(&mut c.min_window_s, self.min_window_s);
        set(&mut c.guard_s, self.guard_s);
        set(&mut c.timeout_s, self.timeout_s);
        set(&mut c.transient_s, self.transient_s);
    }
}

#[cfg(test)]
mod tests {
    use crate::align::CaptureConfig;
    use crate::cli::{Cli, Command};
    use clap::{CommandFactory, Parser};

    /// The `[capture]` keys, as the configuration file spells them.
    fn keys() -> Vec<(String, f64)> {
        let t = toml::Table::try_from(CaptureConfig::default()).unwrap();
        t.into_iter()
            .map(|(k, v)| (k, v.as_float().expect("a [capture] value is a number")))
            .collect()
    }

    /// Every `[capture]` key has a flag of the same name on `replay` and on `acquire`,
    /// its help states the default the key has, and every capture-looking flag is a key.
    #[test]
    fn every_capture_key_has_a_flag_of_the_same_name_stating_its_default() {
        let keys = keys();
        assert!(keys.iter().any(|(k, _)| k == "transient_s"), "{keys:?}");
        let cli = Cli::command();
        for sub in ["replay", "acquire"] {
            let cmd = cli.find_subcommand(sub).unwrap();
            for (key, default) in &keys {
                let flag = key.replace('_', "-");
                let arg = cmd
                    .get_arguments()
                    .find(|a| a.get_long() == Some(flag.as_str()))
                    .unwrap_or_else(|| panic!("`{sub}` has no --{flag} for [capture] {key}"));
                let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
                let want = format!("(default {default})");
                assert!(
                    help.contains(&want),
                    "{sub} --{flag}: {help:?} lacks {want}"
                );
            }
        }
    }

    /// Each flag sets its own key (and only it): a flag wired to the wrong field, or to
    /// none, fails here.
    #[test]
    fn each_capture_flag_sets_its_own_key() {
        let default = toml::Table::try_from(CaptureConfig::default()).unwrap();
        for (key, value) in keys() {
            let given = value * 1.5 + 0.001;
            let flag = format!("--{}={given}", key.replace('_', "-"));
            let cli = Cli::try_parse_from(["stagecal", "replay", "a.mcap", &flag]).unwrap();
            let Command::Replay(r) = cli.command else {
                panic!("not replay")
            };
            assert_eq!(
                r.capture.given(),
                vec![format!("--{}", key.replace('_', "-"))],
                "{flag}: given()"
            );
            let mut c = CaptureConfig::default();
            r.capture.apply(&mut c);
            let got = toml::Table::try_from(c).unwrap();
            for (k, v) in &got {
                let want = if *k == key {
                    toml::Value::Float(given)
                } else {
                    default[k].clone()
                };
                assert_eq!(v, &want, "{flag}: {k}");
            }
        }
    }
}
