//! The operator console: the pages, scripts and styles the daemon serves at `/` and
//! `/console/{file}` (routes in `super::api`), every byte compiled into the binary
//! (`include_bytes!`), so it works offline on a lab PC with no CDN and no build step.
//!
//! It owns the asset table ([`ASSETS`]: name, media type, bytes) and the one generated
//! file, `config.json` ([`config_json`]: the presets the new-session form offers, each
//! with its plan for an interactive session, the capture parameters the live page
//! shows, the preview rate). The pages are static HTML with small vanilla scripts that
//! talk to the same `/api/v1` as every other client; the charts are uPlot, vendored
//! under `vendor/uplot/` (see its README: version, origin, MIT licence).

use crate::config::Config;
use crate::model::ScrewCommand;
use crate::source::sim::{SimConfig, PRESETS};
use axum::body::Bytes;
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};
use serde_json::{json, Value};

/// One embedded file: its name under `/console/`, media type and bytes.
pub struct Asset {
    /// The file name (`/console/<name>`).
    pub name: &'static str,
    /// The `Content-Type` it is served with.
    pub media_type: &'static str,
    /// The bytes.
    pub bytes: &'static [u8],
}

const HTML: &str = "text/html; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";
const JS: &str = "text/javascript; charset=utf-8";
const TEXT: &str = "text/plain; charset=utf-8";

/// The embedded files, by name. `index.html` is also served at `/`.
pub const ASSETS: &[Asset] = &[
    Asset {
        name: "index.html",
        media_type: HTML,
        bytes: include_bytes!("assets/index.html"),
    },
    Asset {
        name: "session.html",
        media_type: HTML,
        bytes: include_bytes!("assets/session.html"),
    },
    Asset {
        name: "compare.html",
        media_type: HTML,
        bytes: include_bytes!("assets/compare.html"),
    },
    Asset {
        name: "compare.js",
        media_type: JS,
        bytes: include_bytes!("assets/compare.js"),
    },
    Asset {
        name: "console.css",
        media_type: CSS,
        bytes: include_bytes!("assets/console.css"),
    },
    Asset {
        name: "common.js",
        media_type: JS,
        bytes: include_bytes!("assets/common.js"),
    },
    Asset {
        name: "sessions.js",
        media_type: JS,
        bytes: include_bytes!("assets/sessions.js"),
    },
    Asset {
        name: "session.js",
        media_type: JS,
        bytes: include_bytes!("assets/session.js"),
    },
    Asset {
        name: "uPlot.iife.min.js",
        media_type: JS,
        bytes: include_bytes!("vendor/uplot/uPlot.iife.min.js"),
    },
    Asset {
        name: "uPlot.min.css",
        media_type: CSS,
        bytes: include_bytes!("vendor/uplot/uPlot.min.css"),
    },
    Asset {
        name: "uPlot.LICENSE",
        media_type: TEXT,
        bytes: include_bytes!("vendor/uplot/LICENSE"),
    },
];

/// The generated file's name.
pub const CONFIG_JSON: &str = "config.json";

/// The embedded file `name`, if there is one.
pub fn asset(name: &str) -> Option<&'static Asset> {
    ASSETS.iter().find(|a| a.name == name)
}

/// Headers every console response carries: no inline script, nothing from elsewhere
/// (the console talks to this daemon only), no sniffing, and revalidation (a new
/// binary serves new files at the same names).
pub const HEADERS: [(&str, &str); 3] = [
    (
        "content-security-policy",
        "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'",
    ),
    ("x-content-type-options", "nosniff"),
    ("cache-control", "no-cache"),
];

/// A console file with its media type and [`HEADERS`].
fn response(media_type: &'static str, body: Bytes) -> Response {
    let mut res = ([(header::CONTENT_TYPE, media_type)], body).into_response();
    for (k, v) in HEADERS {
        res.headers_mut().insert(k, HeaderValue::from_static(v));
    }
    res
}

/// `/`: the sessions page (`index.html`).
pub fn index() -> Response {
    let page = asset("index.html").map_or(&b""[..], |a| a.bytes);
    response(HTML, Bytes::from_static(page))
}

/// `/console/{name}`: an embedded file, or `config.json` made from `config`; `None`
/// for any other name.
pub fn file(config: &Config, name: &str) -> Option<Response> {
    if name == CONFIG_JSON {
        return Some(response(
            "application/json",
            Bytes::from(config_json(config).to_string()),
        ));
    }
    asset(name).map(|a| response(a.media_type, Bytes::from_static(a.bytes)))
}

/// `config.json`: what the pages need from the daemon's configuration and the twin's
/// presets. Per preset: its axis, screw pitch and the input targets of one upward pass
/// with their screw angles (`target_deg = input_um · 360 / pitch_um`), the plan an
/// interactive session's operator follows.
pub fn config_json(config: &Config) -> Value {
    let presets: Vec<Value> = PRESETS
        .iter()
        .filter_map(|name| {
            let c = SimConfig::preset(name).ok()?;
            let pitch = c.session.pitch_um;
            let plan: Vec<Value> = c
                .program
                .targets()
                .into_iter()
                .map(|um| json!({ "input_um": um, "target_deg": ScrewCommand::deg_for_input_um(um, pitch) }))
                .collect();
            Some(json!({
                "name": name,
                "axis": c.program.axis,
                "pitch_um": pitch,
                "plan": plan,
            }))
        })
        .collect();
    let cap = &config.capture;
    json!({
        "version": env!("CARGO_PKG_VERSION"),
        "preview_hz": config.console.preview_hz,
        "capture": {
            "band_um": cap.band_um,
            "band_noise_factor": cap.band_noise_factor,
            "dwell_s": cap.dwell_s,
            "window_s": cap.window_s,
            "timeout_s": cap.timeout_s,
        },
        "speed": { "min": crate::pipeline::live::SPEED.0, "max": crate::pipeline::live::SPEED.1 },
        "presets": presets,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_asset_is_named_once_and_not_empty() {
        for (i, a) in ASSETS.iter().enumerate() {
            assert!(!a.bytes.is_empty(), "{}", a.name);
            assert!(
                ASSETS[..i].iter().all(|b| b.name != a.name),
                "{} twice",
                a.name
            );
            assert_ne!(a.name, CONFIG_JSON);
        }
    }

    #[test]
    fn the_plan_of_paper_x_is_its_sweep_in_screw_degrees() {
        let v = config_json(&Config::default());
        let p = v["presets"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == "paper-x")
            .unwrap();
        assert_eq!(p["axis"], "x");
        let plan = p["plan"].as_array().unwrap();
        assert_eq!(plan.len(), 32);
        let last = &plan[31];
        assert_eq!(last["input_um"], 350.0);
        assert_eq!(last["target_deg"], 630.0); // 350 µm / 200 µm × 360°
        assert_eq!(v["presets"].as_array().unwrap().len(), PRESETS.len());
        assert_eq!(v["preview_hz"], 20.0);
    }
}
