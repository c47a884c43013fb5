//! Does the score find the leader's influence where it is known? Three generated worlds
//! (`cf-scan synth --interaction normal|strong|none`), each fitted and scanned with the default
//! settings, against the generator's counterfactual influence (`schemas/groundtruth.md`).
//!
//! The bounds come from 14 worlds of each kind (one recording of 3 minutes, seeds 21–25 and
//! 31–37, and of 4 minutes, seeds 11 and 12; scanned with `--seed 1`; release build; the table
//! is in `docs/groundtruth.md`, made by `examples/controls.sh`), of which this test runs seed 31.
//! Each bound is stated with the range measured and sits below its smallest figure, most of
//! them well below (not the normal world's Spearman, 0.1 against 0.108): one recording of 3–4
//! minutes (40–310 pairs) varies a good deal between seeds.

mod common;

use common::cf_scan;
use serde_json::Value;

/// Generates one 3-minute recording of `world` (seed 31) and scans it with the defaults
/// (`--seed 1`, as the measurements).
fn scan_world(world: &str) -> Value {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let out = tmp.path().join("scan");
    let o = cf_scan(&[
        "synth",
        "--out",
        data.to_str().unwrap(),
        "--minutes",
        "3",
        "--seed",
        "31",
        "--interaction",
        world,
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = cf_scan(&[
        "scan",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "1",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    let s = common::summary(&out);
    eprintln!("{world}: {stdout}");
    s
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// Mean influence of the subset `stem` (e.g. `interactive_3pct`), m/s².
fn subset_influence(s: &Value, stem: &str) -> f64 {
    let subs = s["sampling"]["subsets"].as_array().unwrap();
    let x = subs
        .iter()
        .find(|x| x["file"] == format!("subsets/{stem}.parquet"))
        .unwrap_or_else(|| panic!("no subset {stem}"));
    f(&x["mean_influence_m_s2"])
}

/// Lower bounds of one world with interaction.
struct Bounds {
    /// Spearman(js, influence) and js's ROC AUC for the top 10 % influence.
    spearman: f64,
    auc: f64,
    /// Mean influence of interactive 3 % over random 3 % and over non-interactive 3 %, and of
    /// interactive 10 % over random 10 %.
    int3_rnd3: f64,
    int3_non3: f64,
    int10_rnd10: f64,
}

/// What both worlds with interaction must show: js ranks the influence, and the interactive
/// subsets hold far more of it than the random and non-interactive ones.
fn assert_js_finds_influence(s: &Value, world: &str, b: &Bounds) {
    let g = &s["groundtruth_influence"];
    let (rho, auc) = (f(&g["spearman_js"]), f(&g["auc_top_js"]));
    assert!(
        rho > b.spearman,
        "{world}: Spearman(js, influence) {rho} ≤ {}",
        b.spearman
    );
    assert!(
        auc > b.auc,
        "{world}: ROC AUC of js for the top 10 % influence {auc} ≤ {}",
        b.auc
    );
    let (int3, rnd3, non3) = (
        subset_influence(s, "interactive_3pct"),
        subset_influence(s, "random_3pct"),
        subset_influence(s, "non_interactive_3pct"),
    );
    assert!(
        int3 > b.int3_rnd3 * rnd3 && int3 > b.int3_non3 * non3,
        "{world}: mean influence of interactive 3 % {int3}, random {rnd3}, non-interactive {non3}"
    );
    let (int10, rnd10) = (
        subset_influence(s, "interactive_10pct"),
        subset_influence(s, "random_10pct"),
    );
    assert!(
        int10 > b.int10_rnd10 * rnd10,
        "{world}: mean influence of interactive 10 % {int10}, random {rnd10}"
    );
}

#[test]
fn in_the_normal_world_js_ranks_the_leaders_influence() {
    let s = scan_world("normal");
    // Measured: Spearman 0.11–0.34 (0.11 on one seed: the bound is close there), top-decile
    // AUC 0.66–0.78; interactive 3 % over random 3 %
    // 3.8–7.0x, over non-interactive 5.0–20x; interactive 10 % over random 2.3–3.0x. w2 does
    // worse here (Spearman −0.39–0.25, AUC 0.46–0.76) and the mode labels are the weak truth
    // that the influence replaces (js's AUC for reacting against drifting frames 0.47–0.66):
    // neither is asserted.
    let b = Bounds {
        spearman: 0.1,
        auc: 0.6,
        int3_rnd3: 2.5,
        int3_non3: 2.5,
        int10_rnd10: 1.6,
    };
    assert_js_finds_influence(&s, "normal", &b);
}

#[test]
fn in_the_strong_world_js_and_w2_rank_the_leaders_influence() {
    let s = scan_world("strong");
    // Measured: Spearman 0.26–0.48, top-decile AUC 0.73–0.84; interactive 3 % over random 3 %
    // 2.2–12x, over non-interactive 11–27x; interactive 10 % over random 2.3–4.9x.
    let b = Bounds {
        spearman: 0.2,
        auc: 0.66,
        int3_rnd3: 1.6,
        int3_non3: 4.0,
        int10_rnd10: 1.6,
    };
    assert_js_finds_influence(&s, "strong", &b);
    let g = &s["groundtruth_influence"];
    // Measured: Spearman 0.24–0.53, AUC 0.75–0.90.
    assert!(f(&g["spearman_w2"]) > 0.15, "{g}");
    assert!(f(&g["auc_top_w2"]) > 0.68, "{g}");
    // Nobody drifts in this world.
    assert_eq!(s["groundtruth_auc"]["drifting_frames"], 0);
}

#[test]
fn in_the_null_world_js_is_small() {
    let s = scan_world("none");
    let g = &s["groundtruth_influence"];
    // By construction nobody responds to a leader: the influence is 0 on every frame, so
    // there is nothing to rank and no subset can hold more of it than another.
    assert_eq!(f(&g["influence_m_s2"]["zero_fraction"]), 1.0, "{g}");
    assert!(
        g["spearman_js"].is_null() && g["auc_top_js"].is_null(),
        "{g}"
    );
    assert!(
        subset_influence(&s, "interactive_3pct") <= subset_influence(&s, "random_3pct"),
        "{g}"
    );
    // What can fail: the score itself. Measured in the null world js median 0.0003–0.0007 and
    // 99th percentile 0.006–0.041 nats; in the normal and strong worlds the median is at least
    // 0.032 and the 99th percentile at least 0.41. The bounds sit an order of magnitude above
    // the null world's median and 2.4x above its largest 99th percentile, and well below the
    // other worlds' figures: a model that saw leader information where there is none fails.
    let js = &s["intensity"]["js_nats"];
    assert!(f(&js["p50"]) < 0.005, "null world js median {}", js["p50"]);
    assert!(
        f(&js["p99"]) < 0.1,
        "null world js 99th percentile {}",
        js["p99"]
    );
}
