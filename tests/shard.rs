//! The shard/merge protocol as schedulers run it: N `cf-scan scan --shard auto/N` processes at
//! once with the variables a Kubernetes Indexed Job or a Slurm job array sets, writing into one
//! output root, then `cf-scan merge`; the merged outputs equal a single scan byte for byte
//! (scores, subsets, histograms, frame table; summary without timings).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Five recordings of 30 s, and a small model fitted on them.
fn setup(tmp: &Path) -> (PathBuf, PathBuf) {
    let data = tmp.join("data");
    let synth = cf_scan::synth::SynthOptions {
        recordings: 5,
        minutes: 0.5,
        seed: 23,
        lanes: 2,
        ..Default::default()
    };
    cf_scan::synth::generate(&data, &synth, |_| {}).unwrap();
    let model = tmp.join("model.json");
    common::fit_small_model(&data, &model, 3);
    (data, model)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Runs shards `0..n` concurrently, each with the environment `env(i)`, into `root/{shard}`.
fn run_shards(
    data: &Path,
    model: &Path,
    root: &Path,
    spec: &str,
    extra: &[&str],
    n: usize,
    env: impl Fn(usize) -> Vec<(String, String)>,
) {
    let children: Vec<_> = (0..n)
        .map(|i| {
            let mut c = Command::new(env!("CARGO_BIN_EXE_cf-scan"));
            c.args([
                "scan",
                s(data),
                "--model",
                s(model),
                "--shard",
                spec,
                "--quiet",
            ])
            .arg("--out")
            .arg(root.join("{shard}"))
            .args(extra)
            .env_remove("JOB_COMPLETION_INDEX")
            .env_remove("SLURM_ARRAY_TASK_ID");
            for (k, v) in env(i) {
                c.env(k, v);
            }
            c.stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for (i, c) in children.into_iter().enumerate() {
        ok(&c.wait_with_output().unwrap(), &format!("shard {i} of {n}"));
    }
}

fn parts(root: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(root)
        .unwrap()
        .map(|e| e.unwrap().path().display().to_string())
        .collect();
    v.sort();
    v
}

fn merge(parts: &[String], out: &Path) -> Output {
    let mut args = vec!["merge", "--quiet", "--out", s(out)];
    args.extend(parts.iter().map(String::as_str));
    common::cf_scan(&args)
}

#[test]
fn shards_under_kubernetes_and_slurm_variables_merge_into_the_single_scan() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, model) = setup(tmp.path());
    for (per, extra) in [
        (
            "population",
            vec!["--per", "population", "--fractions", "3,10"],
        ),
        ("pair", vec!["--fractions", "10", "--review", "3"]),
    ] {
        let single = tmp.path().join(format!("single-{per}"));
        let mut args = vec!["scan", s(&data), "--model", s(&model), "--quiet", "--out"];
        args.push(s(&single));
        args.extend(&extra);
        ok(&common::cf_scan(&args), "single scan");
        let counts: &[usize] = if per == "population" {
            &[1, 2, 5]
        } else {
            &[2]
        };
        for &n in counts {
            let root = tmp.path().join(format!("parts-{per}-{n}"));
            if n == 5 {
                // A Slurm array --array=0-4.
                run_shards(&data, &model, &root, "auto", &extra, n, |i| {
                    vec![
                        ("SLURM_ARRAY_TASK_ID".into(), i.to_string()),
                        ("SLURM_ARRAY_TASK_MIN".into(), "0".into()),
                        ("SLURM_ARRAY_TASK_MAX".into(), "4".into()),
                        ("SLURM_ARRAY_TASK_STEP".into(), "1".into()),
                        ("SLURM_ARRAY_TASK_COUNT".into(), "5".into()),
                    ]
                });
            } else {
                run_shards(&data, &model, &root, &format!("auto/{n}"), &extra, n, |i| {
                    vec![("JOB_COMPLETION_INDEX".into(), i.to_string())]
                });
            }
            let mut ps = parts(&root);
            assert_eq!(ps.len(), n, "{:?}", ps);
            // Given in any order.
            ps.reverse();
            let merged = tmp.path().join(format!("merged-{per}-{n}"));
            ok(&merge(&ps, &merged), "merge");
            common::same_outputs(&single, &merged, &format!("per {per}, {n} shards"));
        }
    }
    // Missing and duplicated shards are errors naming them; nothing is written.
    let root = tmp.path().join("parts-population-5");
    let mut ps = parts(&root);
    let gone = ps.remove(3);
    let out = tmp.path().join("bad");
    let o = merge(&ps, &out);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("shard 3 of 5 missing"),
        "{e}"
    );
    let dup = tmp.path().join("copy-of-2");
    copy_dir(Path::new(&ps[2]), &dup);
    ps.push(gone);
    ps.push(dup.display().to_string());
    let o = merge(&ps, &out);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("shard 2 of 5 is given twice") && e.contains("copy-of-2"),
        "{e}"
    );
    assert!(!out.exists());
    // Shards of different runs (another shard count) do not merge.
    let mut mixed = parts(&tmp.path().join("parts-population-2"));
    mixed.push(parts(&root)[0].clone());
    let o = merge(&mixed, &out);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("of 2"), "{e}");
    // A manifest that does not hold together is an error naming it, never a panic.
    for (what, edit) in [
        ("count 0", r#""count": 0"#),
        ("index past count", r#""index": 9"#),
    ] {
        let bad = tmp
            .path()
            .join(format!("edited-{}", what.replace(' ', "-")));
        copy_dir(Path::new(&parts(&root)[1]), &bad);
        let text = std::fs::read_to_string(bad.join("partial.json")).unwrap();
        let key = edit.split(':').next().unwrap();
        let start = text.find(key).unwrap();
        let end = start + text[start..].find([',', '\n']).unwrap();
        std::fs::write(
            bad.join("partial.json"),
            format!("{}{edit}{}", &text[..start], &text[end..]),
        )
        .unwrap();
        let mut ps = parts(&root);
        ps[1] = bad.display().to_string();
        let o = merge(&ps, &out);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && e.contains("partial.json"),
            "{what}: {e}"
        );
    }
    // Shards of other settings neither.
    let mut other = parts(&tmp.path().join("parts-pair-2"));
    other[1] = parts(&tmp.path().join("parts-population-2"))[1].clone();
    let o = merge(&other, &out);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("other settings"), "{e}");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

#[test]
fn shards_into_one_directory_never_mix() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, model) = setup(tmp.path());
    // Both shards of a run told to write the same directory: one wins, the other fails, and
    // the directory holds one complete partial.
    let out = tmp.path().join("same");
    let children: Vec<_> = (0..2)
        .map(|i| {
            Command::new(env!("CARGO_BIN_EXE_cf-scan"))
                .args([
                    "scan",
                    s(&data),
                    "--model",
                    s(&model),
                    "--quiet",
                    "--out",
                    s(&out),
                ])
                .args(["--shard", &format!("{i}/2")])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let outs: Vec<Output> = children
        .into_iter()
        .map(|c| c.wait_with_output().unwrap())
        .collect();
    let won = outs.iter().filter(|o| o.status.success()).count();
    assert_eq!(
        won,
        1,
        "{:?}",
        outs.iter()
            .map(|o| String::from_utf8_lossy(&o.stderr).to_string())
            .collect::<Vec<_>>()
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("partial.json")).unwrap()).unwrap();
    let index = manifest["shard"]["index"].as_u64().unwrap();
    assert!(outs[index as usize].status.success());
    assert_eq!(
        common::listing(&out),
        [
            cf_scan::io::MARKER,
            "frames.parquet",
            "model.json",
            "partial.json",
            "scores.parquet"
        ]
    );
    // A shard needs a model file: fitting per shard would give every shard another model.
    let o = common::cf_scan(&[
        "scan",
        s(&data),
        "--shard",
        "0/2",
        "--out",
        s(&tmp.path().join("x")),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--model"), "{e}");
    // A partial directory that is not one.
    std::fs::write(out.join("partial.json"), "{\"format\": 1}").unwrap();
    let o = merge(&[out.display().to_string()], &tmp.path().join("m"));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("partial.json"), "{e}");
}

#[test]
fn fit_on_a_size_weighted_sample_of_inputs_is_reproducible() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let synth = cf_scan::synth::SynthOptions {
        recordings: 5,
        minutes: 0.5,
        seed: 29,
        lanes: 2,
        ..Default::default()
    };
    cf_scan::synth::generate(&data, &synth, |_| {}).unwrap();
    let fit = |out: &Path, seed: &str| {
        let o = common::cf_scan(&[
            "fit",
            s(&data),
            "--out",
            s(out),
            "--components",
            "2",
            "--n-init",
            "1",
            "--sample-inputs",
            "2",
            "--seed",
            seed,
            "--quiet",
        ]);
        ok(&o, "fit");
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let (a, b, c) = (
        tmp.path().join("a.json"),
        tmp.path().join("b.json"),
        tmp.path().join("c.json"),
    );
    let said = fit(&a, "4");
    assert!(said.contains("reading 2 of 5 inputs"), "{said}");
    fit(&b, "4");
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&a).unwrap()).unwrap();
    let read: Vec<&str> = m["provenance"]["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(read.len(), 2, "{read:?}");
    assert!(read.iter().all(|p| p.ends_with("_tracks.csv")), "{read:?}");
    // Every training pair comes from an input that was read (pair ids `highd:REC:...`).
    let recs: Vec<String> = read
        .iter()
        .map(|p| {
            let name = Path::new(p)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .to_string();
            let n: u32 = name[..2].parse().unwrap();
            format!("highd:{n}:")
        })
        .collect();
    let pairs = m["provenance"]["training_pairs"].as_array().unwrap();
    assert!(!pairs.is_empty());
    for id in pairs {
        let id = id.as_str().unwrap();
        assert!(
            recs.iter().any(|r| id.starts_with(r.as_str())),
            "{id} not from {recs:?}"
        );
    }
    // Another seed, another sample (five inputs give ten pairs of inputs).
    let mut other = false;
    for seed in ["5", "6", "7", "8"] {
        fit(&c, seed);
        let mc: serde_json::Value = serde_json::from_slice(&std::fs::read(&c).unwrap()).unwrap();
        other |= mc["provenance"]["inputs"] != m["provenance"]["inputs"];
    }
    assert!(other, "four other seeds drew the same two inputs");
}
