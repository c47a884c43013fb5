//! Unit tests of `control::calibrate`.

use super::*;

#[test]
fn normal_quantiles() {
    assert!(norm_ppf(0.5).abs() < 1e-12);
    assert!((norm_ppf(0.975) - 1.959_963_984_540_054).abs() < 1e-8);
    assert!((norm_ppf(0.001) + 3.090_232_306_167_813_5).abs() < 1e-8);
}

#[test]
fn diagnostics_of_independent_chains() {
    // Four chains of i.i.d. normals: R-hat ≈ 1, ESS ≈ the number of draws.
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let chains: Vec<Vec<f64>> = (0..4)
        .map(|_| (0..1000).map(|_| StandardNormal.sample(&mut rng)).collect())
        .collect();
    let all: Vec<f64> = chains.concat();
    let d = diagnose(&chains, &all);
    assert!((d.rhat - 1.0).abs() < 0.01, "{}", d.rhat);
    assert!(d.ess_bulk > 3000.0 && d.ess_bulk < 5000.0, "{}", d.ess_bulk);
    // A chain stuck elsewhere shows in R-hat.
    let mut bad = chains.clone();
    bad[0].iter_mut().for_each(|x| *x += 3.0);
    let d = diagnose(&bad, &bad.concat());
    assert!(d.rhat > 1.1, "{}", d.rhat);
}

#[test]
fn gradient_of_the_log_density() {
    let rows: Vec<Row> = (0..50)
        .map(|i| {
            let v = 10.0 + 0.3 * i as f64;
            Row {
                v,
                dv: (i % 7) as f64 - 3.0,
                gap: 15.0 + i as f64,
                v_next: v + 0.05 * ((i % 5) as f64 - 2.0),
            }
        })
        .collect();
    let post = Posterior {
        rows: std::sync::Arc::new(rows),
        prior: Prior::default(),
        dt: 0.2,
    };
    let z = [0.1, -0.2, 0.05, 0.2, -0.1, (0.4f64).ln()];
    let mut g = [0.0; 6];
    post.eval(&z, &mut g);
    for i in 0..6 {
        let mut zp = z;
        zp[i] += 1e-6;
        let mut zm = z;
        zm[i] -= 1e-6;
        let mut tmp = [0.0; 6];
        let fd = (post.eval(&zp, &mut tmp) - post.eval(&zm, &mut tmp)) / 2e-6;
        assert!(
            (g[i] - fd).abs() < 1e-4 * fd.abs().max(1.0),
            "{i}: {} vs {fd}",
            g[i]
        );
    }
}

/// The time step comes from the subset's `dt_s`; a `--dt` that disagrees is refused, one that
/// agrees is accepted, and a subset without the column needs `--dt`; nulls and varying steps
/// are errors naming the row.
#[test]
fn time_step_from_the_subset() {
    use arrow::array::{ArrayRef, Float64Array, RecordBatch};
    use std::sync::Arc;
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, dt: Option<Vec<Option<f64>>>, v: Vec<Option<f64>>| {
        let n = v.len();
        let f = |x: Vec<Option<f64>>| Arc::new(Float64Array::from(x)) as ArrayRef;
        let mut cols = vec![
            ("v_foll", f(v)),
            ("dv", f(vec![Some(0.5); n])),
            ("gap", f(vec![Some(20.0); n])),
            ("v_foll_next", f(vec![Some(10.1); n])),
        ];
        if let Some(d) = dt {
            cols.push(("dt_s", f(d)));
        }
        let b = RecordBatch::try_from_iter(cols).unwrap();
        let p = dir.path().join(name);
        let mut w = crate::io::BatchWriter::create(&p, b.schema()).unwrap();
        w.write(&b).unwrap();
        w.finish().unwrap();
        p
    };
    let p = write("a.parquet", Some(vec![Some(0.1); 3]), vec![Some(10.0); 3]);
    let s = read_subset(&p, None).unwrap();
    assert_eq!(s.dt_s, Some(0.1));
    assert_eq!(s.time_step(&p, None).unwrap(), 0.1);
    assert_eq!(s.time_step(&p, Some(0.1)).unwrap(), 0.1);
    let e = s.time_step(&p, Some(0.2)).unwrap_err().to_string();
    assert!(
        e.contains("a.parquet") && e.contains("0.1 s") && e.contains("0.2"),
        "{e}"
    );

    let p = write("b.parquet", None, vec![Some(10.0); 3]);
    let s = read_subset(&p, None).unwrap();
    assert_eq!(s.time_step(&p, Some(0.04)).unwrap(), 0.04);
    assert!(
        s.time_step(&p, None)
            .unwrap_err()
            .to_string()
            .contains("--dt")
    );

    let p = write(
        "c.parquet",
        Some(vec![Some(0.1), Some(0.2)]),
        vec![Some(10.0); 2],
    );
    let e = read_subset(&p, None).unwrap_err().to_string();
    assert!(e.contains("row 1") && e.contains("one time step"), "{e}");
    let p = write(
        "d.parquet",
        Some(vec![Some(0.1); 2]),
        vec![Some(10.0), None],
    );
    let e = read_subset(&p, None).unwrap_err().to_string();
    assert!(e.contains("row 1") && e.contains("null"), "{e}");
}
