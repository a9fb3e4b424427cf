//! Control-chart limits over a history of nights against hand-computed values, an
//! out-of-control night; `report.json` without `nightly` is report v1; and
//! `Reports::run_now` with `generate` and `list_reports`.

use super::*;

#[test]
fn control_limits_over_a_history_and_an_out_of_control_night() {
    let fx = fixture(&["paper-x.mcap"]);
    // 20 earlier nights of an x run whose ratio alternates 0.3000, 0.3002:
    // baseline = those 20 nights (the first 20 of the window with a value);
    // centre = 0.3001, moving ranges all 0.0002 so MR̄ = 0.0002,
    // σ̂ = 0.0002 / 1.128 = 0.000177305, UCL = 0.3001 + 3 · 0.000177305 = 0.300631915,
    // LCL = 0.299568085. Tonight's real run (ratio 0.31247) is above the UCL.
    let run = stagecal::pipeline::replay::replay_file(
        &fx.recordings.join("paper-x.mcap"),
        &Default::default(),
        &|_| {},
    )
    .unwrap();
    let store = Store::open(&fx.data).unwrap();
    for k in 1..=20u64 {
        let date = night().checked_sub_days(chrono::Days::new(k)).unwrap();
        let mut r = run.clone();
        r.stats.ratio.slope = Some(if k % 2 == 0 { 0.3000 } else { 0.3002 });
        let row = RunRow::from_run(&format!("h{k:02}.mcap"), 0, 1, ns(local(date, 1, 0)), 0, &r);
        store
            .put_run(&row, &stagecal::align::CaptureConfig::default())
            .unwrap();
    }
    // One more night just outside the 30-night window does not count.
    let mut r = run.clone();
    r.stats.ratio.slope = Some(9.0);
    let out = night().checked_sub_days(chrono::Days::new(30)).unwrap();
    store
        .put_run(
            &RunRow::from_run("outside.mcap", 0, 1, ns(local(out, 1, 0)), 0, &r),
            &stagecal::align::CaptureConfig::default(),
        )
        .unwrap();
    drop(store);
    let s = make(&fx);
    assert_eq!(s.out_of_control, 1, "{s:?}");
    let js = json(&fx);
    let ratio = &js["nightly"]["trends"]["series"][0];
    assert_eq!(ratio["metric"], "ratio_x");
    assert_eq!(ratio["points"].as_array().unwrap().len(), 21);
    assert_eq!(js["nightly"]["trends"]["first_night"], "2026-11-14");
    let l = &ratio["limits"];
    let close = |key: &str, want: f64| {
        let got = l[key].as_f64().unwrap();
        assert!((got - want).abs() < 1e-9, "{key}: {got} vs {want}");
    };
    close("centre", 0.3001);
    close("mr_bar", 0.0002);
    close("sigma", 0.000177305);
    close("ucl", 0.300631915);
    close("lcl", 0.299568085);
    assert_eq!(l["baseline_points"], 20);
    let ooc = &js["nightly"]["out_of_control"][0];
    assert_eq!(ooc["metric"], "ratio_x");
    assert_eq!(ooc["night"], "2026-12-13");
    assert_eq!(ooc["signal"], "above_ucl");
    // Listed at the top of the page, and marked in the chart.
    keep(&fx, "out-of-control");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    let top = page.find("<h3>Out of control (1)</h3>").expect("listed");
    assert!(top < page.find("id=\"summary\"").unwrap());
    assert!(page[top..].contains("Reduction ratio, x runs</a> on 2026-12-13: 0.31247"));
    assert!(page.contains("out of control: 2026-12-13 (0.31247)"));
    assert!(
        read(&fx, "report.md").contains("- Out of control: Reduction ratio, x runs on 2026-12-13")
    );
}

#[test]
fn report_json_without_nightly_is_report_v1() {
    let fx = fixture(&SHIPPED);
    make(&fx);
    let mut v = json(&fx);
    assert_eq!(v["nightly"]["format"], "stagecal-nightly/1");
    v.as_object_mut().unwrap().remove("nightly");
    let schema: Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("schemas/report.schema.json")).unwrap(),
    )
    .unwrap();
    let validator = jsonschema::draft202012::new(&schema).unwrap();
    let errors: Vec<String> = validator.iter_errors(&v).map(|e| format!("{e}")).collect();
    assert!(errors.is_empty(), "{errors:?}");
    // The runs are named by file name (the store's key), not by a temporary path.
    let names: Vec<&str> = v["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["recording"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["paper-resolution-x.mcap", "paper-x.mcap", "paper-y.mcap"]
    );
}

#[tokio::test]
async fn reports_run_now_writes_a_report_and_lists_it() {
    use stagecal::nightly::scheduler::{list_reports, report_file, Job, Reports};
    use stagecal::nightly::NightlyConfig;
    let fx = fixture(&["paper-x.mcap"]);
    // Modified now: in the 24 h ending now.
    set_mtime(&fx.recordings.join("paper-x.mcap"), Local::now());
    let config = NightlyConfig {
        out_dir: fx.out.clone(),
        ..Default::default()
    };
    let (rec, data, out) = (fx.recordings.clone(), fx.data.clone(), fx.out.clone());
    let reports = Reports::new(config, Local::now, move |job: Job| {
        let o = NightlyOptions::new(job.period, rec.clone(), data.clone(), out.clone());
        async move {
            tokio::task::spawn_blocking(move || generate(&o, None, &Local::now()))
                .await?
                .map_err(Into::into)
        }
    });
    let s = reports.run_now().await.unwrap();
    assert_eq!((s.recordings, s.analyzed), (1, 1));
    let today = Local::now().date_naive().format("%Y-%m-%d").to_string();
    let list = list_reports(&fx.out);
    assert_eq!(list.len(), 1);
    assert_eq!(list[0].date, today);
    assert_eq!(list[0].files.len(), 5);
    let (path, ct) = report_file(&fx.out, &today, Some("index.html")).unwrap();
    assert_eq!(ct, "text/html; charset=utf-8");
    assert!(std::fs::read_to_string(path)
        .unwrap()
        .contains("paper-x.mcap"));
    assert_eq!(reports.last().unwrap().summary.unwrap().date, today);
}
