//! The renderer seam (`stagecal::render`): every document renders each form it lists in
//! `Render::FORMATS`, refuses every other form by name, gives only the parts its
//! `Render::parts` announced, and the command line accepts exactly those forms.

use stagecal::render::{Format, Options, Render, RenderError};
use std::path::Path;
use std::process::Command;

fn check<R: Render>(what: &str, doc: &R) {
    assert!(!R::FORMATS.is_empty(), "{what} has no form");
    for f in Format::ALL {
        let got = doc.render(f, &Options::default());
        if R::FORMATS.contains(&f) {
            let d = got.unwrap_or_else(|e| panic!("{what} as {f}: {e}"));
            assert!(!d.main.is_empty(), "{what} as {f} is empty");
            for (part, _) in &d.parts {
                assert!(
                    R::parts(f).contains(part),
                    "{what} as {f} gave {part:?}, which parts() did not announce"
                );
            }
            if f == Format::Json {
                serde_json::from_str::<serde_json::Value>(&d.main)
                    .unwrap_or_else(|e| panic!("{what} as JSON does not parse: {e}"));
            }
        } else {
            assert!(
                matches!(got, Err(RenderError::NoSuchForm(g)) if g == f),
                "{what} rendered {f}, a form it does not list"
            );
            assert!(R::parts(f).is_empty(), "{what} announces parts of {f}");
        }
    }
}

#[test]
fn every_document_renders_the_forms_it_lists_and_no_other() {
    let recording = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-x.mcap");
    let info = stagecal::format::info::info(&recording).expect("info of a shipped recording");
    check("info", &info);
    let stage = stagecal::stage::description::default_stage().expect("the embedded stage");
    let model = stagecal::stage::command::model_report(&stage, "embedded").expect("the model");
    check("model", &model);
    check(
        "model hinge",
        &stagecal::stage::command::hinge_report(&stage.hinge),
    );
    let run = stagecal::pipeline::replay::replay_file(&recording, &Default::default(), &|_| {})
        .expect("replay of a shipped recording");
    let report = stagecal::run::assemble(vec![run], Vec::new(), false);
    check("report", &report);
}

/// Each command's `--format`: every form of its document by name, `md` and `markdown`
/// alike where Markdown is one, and nothing else.
#[test]
fn every_format_flag_accepts_its_documents_forms_by_every_name() {
    let bin = env!("CARGO_BIN_EXE_stagecal");
    let rec = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/paper-x.mcap");
    let runs: &[(&[&str], &[Format])] = &[
        (
            &["info", rec],
            <stagecal::format::info::Info as Render>::FORMATS,
        ),
        (
            &["replay", rec],
            <stagecal::report::Report as Render>::FORMATS,
        ),
        (
            &["model"],
            <stagecal::stage::command::ModelReport as Render>::FORMATS,
        ),
        (
            &["model", "hinge"],
            <stagecal::stage::command::HingeReport as Render>::FORMATS,
        ),
    ];
    for (args, forms) in runs {
        for f in Format::ALL {
            for name in std::iter::once(f.name()).chain(f.aliases().iter().copied()) {
                let out = Command::new(bin)
                    .args(*args)
                    .args(["--format", name])
                    .output()
                    .expect("run stagecal");
                let code = out.status.code();
                if forms.contains(&f) {
                    assert!(
                        matches!(code, Some(0) | Some(3)),
                        "{args:?} --format {name}: {code:?} {}",
                        String::from_utf8_lossy(&out.stderr)
                    );
                    assert!(
                        !out.stdout.is_empty(),
                        "{args:?} --format {name} printed nothing"
                    );
                } else {
                    assert_eq!(code, Some(2), "{args:?} --format {name} was accepted");
                    assert!(out.stdout.is_empty());
                }
            }
        }
    }
}
