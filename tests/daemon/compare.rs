//! `GET /api/v1/compare`: two recordings' runs side by side. The expected figures are
//! computed here from each run's own report (its GUM budgets), independently of
//! `analysis::compare`: d = b − a, u_c = √(u_a² + u_b²), ν by Welch–Satterthwaite,
//! U = k·u_c with k = t(0.975, ⌊ν⌋), E_n = d / √(U_a² + U_b²).

use super::*;

fn t975(dof: Option<f64>) -> f64 {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    match dof {
        None => 1.959_963_984_540_054,
        Some(v) => StudentsT::new(0.0, 1.0, v.floor())
            .unwrap()
            .inverse_cdf(0.975),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_runs_compare_as_their_own_budgets_say() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    std::fs::create_dir_all(&cfg.daemon.recordings_dir).unwrap();
    for n in ["paper-x.mcap", "paper-y.mcap"] {
        std::fs::copy(format!("recordings/{n}"), cfg.daemon.recordings_dir.join(n)).unwrap();
    }
    let server = start(&cfg).await;
    let addr = server.addr;
    let r = get(addr, "/api/v1/compare?a=paper-x.mcap&b=paper-y.mcap").await;
    assert_eq!(r.status, 200, "{}", r.text());
    let v = r.json();
    let run = |n: &'static str| async move {
        get(addr, &format!("/api/v1/recordings/{n}/report"))
            .await
            .json()["runs"][0]
            .clone()
    };
    let (ra, rb) = (run("paper-x.mcap").await, run("paper-y.mcap").await);
    assert_eq!(v["a"], ra);
    assert_eq!(v["b"], rb);
    for (key, budget) in [
        ("ratio", "/uncertainty/ratio"),
        ("stroke_input_um", "/uncertainty/stroke_um/input"),
        ("stroke_output_um", "/uncertainty/stroke_um/output"),
    ] {
        let (ba, bb) = (ra.pointer(budget).unwrap(), rb.pointer(budget).unwrap());
        let f = |b: &Value, k: &str| b[k].as_f64().unwrap();
        let (ua, ub) = (f(ba, "combined"), f(bb, "combined"));
        let d = f(bb, "value") - f(ba, "value");
        let uc = (ua * ua + ub * ub).sqrt();
        let term = |u: f64, b: &Value| b["effective_dof"].as_f64().map_or(0.0, |nu| u.powi(4) / nu);
        let den = term(ua, ba) + term(ub, bb);
        let nu = (den > 0.0).then(|| uc.powi(4) / den);
        let k = t975(nu);
        let en = d / (f(ba, "expanded").powi(2) + f(bb, "expanded").powi(2)).sqrt();
        let got = &v["comparison"][key];
        let g = |k: &str| got[k].as_f64().unwrap();
        let close = |a: f64, b: f64, what: &str| {
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1e-12),
                "{key} {what}: {a} vs {b}"
            )
        };
        close(g("difference"), d, "d");
        close(g("combined"), uc, "u_c");
        close(g("coverage_factor"), k, "k");
        close(g("expanded"), k * uc, "U");
        close(g("normalised_error"), en, "E_n");
        match nu {
            Some(nu) => close(g("effective_dof"), nu, "nu"),
            None => assert!(got["effective_dof"].is_null()),
        }
        assert_eq!(got["within_expanded"], d.abs() <= k * uc, "{key}");
    }
    for role in ["x", "y", "z"] {
        let sd = |r: &Value| r["errors"][role]["sd_um"].as_f64().unwrap();
        let got = &v["comparison"]["sd_um"][role];
        assert_eq!(
            got["difference"].as_f64().unwrap(),
            sd(&rb) - sd(&ra),
            "{role}"
        );
    }

    // An x run against a y run is said to be one, with the figures.
    let w = v["warnings"].to_string();
    assert!(
        w.contains("a is a run of the x axis and b of the y axis"),
        "{w}"
    );
    // One file under two names is not two runs; a partial run is named as one.
    std::fs::hard_link(
        cfg.daemon.recordings_dir.join("paper-x.mcap"),
        cfg.daemon.recordings_dir.join("alias.mcap"),
    )
    .unwrap();
    let r = get(addr, "/api/v1/compare?a=paper-x.mcap&b=alias.mcap").await;
    assert_error_field(&r, 422, Some("b"), "the same file twice");
    let whole = std::fs::read("recordings/paper-x.mcap").unwrap();
    std::fs::write(
        cfg.daemon.recordings_dir.join("cut.mcap"),
        &whole[..whole.len() / 2],
    )
    .unwrap();
    let r = get(addr, "/api/v1/compare?a=cut.mcap&b=paper-x.mcap").await;
    assert_eq!(r.status, 200, "{}", r.text());
    let w = r.json()["warnings"].to_string();
    assert!(w.contains("a is a PARTIAL run"), "{w}");

    // Each bad request names its parameter.
    // An empty parameter name is refused, and names no field (the message does).
    let r = get(addr, "/api/v1/compare?a=paper-x.mcap&=null").await;
    assert_error_field(&r, 400, None, "an empty parameter name");
    for (query, status, field) in [
        ("a=paper-x.mcap", 400, "b"),
        ("b=paper-x.mcap", 400, "a"),
        ("a=paper-x.mcap&b=paper-y.mcap&c=1", 400, "c"),
        ("a=paper-x.mcap&a=paper-y.mcap&b=paper-y.mcap", 400, "a"),
        ("a=..%2Fx.mcap&b=paper-y.mcap", 400, "a"),
        ("a=paper-x.mcap&b=nope.mcap", 404, "b"),
    ] {
        let r = get(addr, &format!("/api/v1/compare?{query}")).await;
        assert_error_field(&r, status, Some(field), query);
    }
    assert_eq!(server.shutdown().await.unwrap(), 0);
}
