//! Unit tests of `control::simulate`.

use super::*;
use crate::pairs::Samples;

fn policy(m: Idm) -> Policy {
    Policy {
        source: "test".into(),
        draws: vec![m],
        sigma: vec![0.1],
        sampling: None,
    }
}

/// A pair whose follower is the IDM `m` itself behind a leader that brakes and recovers.
fn idm_pair(m: &Idm, n: usize) -> Pair {
    let dt = 0.2;
    let mut s = Samples::default();
    let (mut xl, mut vl) = (40.0, 20.0);
    let (mut xf, mut vf) = (40.0 - m.equilibrium_gap(20.0), 20.0);
    for i in 0..n {
        let al = if (50..70).contains(&i) {
            -1.5
        } else if (70..90).contains(&i) {
            1.0
        } else {
            0.0
        };
        let af = m.accel(vf, vf - vl, xl - xf);
        s.frame.push(i as i64);
        s.t_s.push(i as f64 * dt);
        s.v_foll.push(vf);
        s.a_foll.push(af);
        s.v_lead.push(vl);
        s.a_lead.push(Some(al));
        s.dv.push(vf - vl);
        s.gap.push(xl - xf);
        s.lane.push(None);
        let (v1, d) = ballistic_step(vf, af, dt);
        vf = v1;
        xf += d;
        let (v1, d) = ballistic_step(vl, al, dt);
        vl = v1;
        xl += d;
    }
    Pair {
        pair_id: "test:idm".into(),
        source: "test".into(),
        recording: "r".into(),
        follower_id: None,
        leader_id: None,
        len_foll: None,
        len_lead: None,
        samples: s,
    }
}

fn toy_scorer() -> (Scorer, WindowSpec) {
    // A one-component joint Gaussian over the 23 dimensions with the leader block
    // correlated with the future: a fixed, valid model for the loop.
    let spec = WindowSpec::default();
    let d = spec.dim();
    let mut cov = vec![0.0; d * d];
    for i in 0..d {
        cov[i * d + i] = 1.0;
    }
    for f in 20..23 {
        for l in 5..15 {
            cov[f * d + l] = 0.05;
            cov[l * d + f] = 0.05;
        }
    }
    let g = crate::model::Gmm {
        dim: d,
        weights: vec![0.5, 0.5],
        means: vec![vec![0.0; d], vec![0.5; d]],
        covs: vec![cov.clone(), cov.iter().map(|c| 2.0 * c).collect()],
    };
    let b = spec.blocks();
    let sc = Scorer::new(
        &g,
        spec.cond_dim(),
        b.s_lead,
        b.a_future,
        Default::default(),
    )
    .unwrap();
    (sc, spec)
}

#[test]
fn the_true_idm_reproduces_the_human_and_switching_between_equals_is_a_no_op() {
    let m = Idm::new([30.0, 2.0, 1.4, 1.2, 2.0]);
    let p = idm_pair(&m, 150);
    let pol = policy(m);
    let pols = Policies {
        int: &pol,
        non: &pol,
        rand: &pol,
    };
    let (scorer, spec) = toy_scorer();
    let o = SimOptions {
        runs: 2,
        seed: 1,
        i0: 0.01,
        beta: default_beta(0.01),
        score: Score::Js,
        keep_runs: 1,
    };
    let r = simulate_pair(&p, &pols, &scorer, &spec, 0.2, &Strategy::ALL, &o).unwrap();
    assert_eq!(r.stretch, [0, 150]);
    for (s, runs) in &r.results {
        assert_eq!(runs.len(), 2);
        for met in runs {
            // The human here is the same IDM with the same update: zero error.
            assert!(met.gap_rmse < 1e-9, "{s:?} {}", met.gap_rmse);
            assert!(met.speed_rmse < 1e-9);
            assert_eq!(met.collision, 0.0);
        }
    }
    // ψ follows its definition, the intensity is a valid JS.
    for (s, tr) in &r.traces {
        for i in 5..149 {
            assert!(tr.intensity[i] >= 0.0 && tr.intensity[i] <= std::f64::consts::LN_2);
            let want = match s {
                Strategy::Int => 1.0,
                Strategy::Non | Strategy::Rand => 0.0,
                Strategy::Hard => f64::from(u8::from(tr.intensity[i] > o.i0)),
                Strategy::Soft => sigmoid((tr.intensity[i] - o.i0) / o.beta),
            };
            assert!((tr.psi[i] - want).abs() < 1e-12);
        }
    }
    assert!(r.human_jerk_rms > 0.0);
}

#[test]
fn a_timid_policy_keeps_larger_gaps_and_metrics_are_as_defined() {
    let m = Idm::new([30.0, 2.0, 1.0, 1.2, 2.0]);
    let p = idm_pair(&m, 120);
    let timid = policy(Idm::new([30.0, 4.0, 2.0, 1.2, 2.0]));
    let bold = policy(Idm::new([30.0, 0.5, 0.4, 1.2, 2.0]));
    let pols = Policies {
        int: &timid,
        non: &bold,
        rand: &bold,
    };
    let (scorer, spec) = toy_scorer();
    let o = SimOptions {
        runs: 1,
        seed: 0,
        i0: 0.0,
        beta: 1.0,
        score: Score::W2,
        keep_runs: 1,
    };
    let r = simulate_pair(&p, &pols, &scorer, &spec, 0.2, &Strategy::ALL, &o).unwrap();
    let get = |s: Strategy| r.results.iter().find(|x| x.0 == s).unwrap().1[0];
    let tr = |s: Strategy| &r.traces.iter().find(|x| x.0 == s).unwrap().1;
    let (int, non) = (get(Strategy::Int), get(Strategy::Non));
    // The timid follower falls back: larger gaps, never closer than the human.
    assert!(int.safety_rmse < 1e-9 && int.gap_rmse > 1.0);
    assert!(non.safety_rmse > 1.0);
    // Recompute the metrics of π_non from its trace by hand.
    let t = tr(Strategy::Non);
    let sim: Vec<usize> = (6..120).collect();
    let rmse = (sim
        .iter()
        .map(|&i| (t.gap[i] - p.samples.gap[i]).powi(2))
        .sum::<f64>()
        / sim.len() as f64)
        .sqrt();
    assert!((rmse - non.gap_rmse).abs() < 1e-12);
    assert_eq!(int.time_psi, 114.0 * 0.2);
    assert_eq!(non.time_psi, 0.0);
    // The warm-up is the human's.
    assert_eq!(&t.gap[..6], &p.samples.gap[..6]);
    // w2 is non-negative; with I0 = 0 hard switching is π_int wherever I > 0.
    let th = tr(Strategy::Hard);
    assert!(th.intensity[5..119].iter().all(|&i| i >= 0.0));
}

#[test]
fn stretches_and_jerk() {
    let t = [0.0, 0.2, 0.4, 1.0, 1.2, 1.4, 1.6, 3.0];
    assert_eq!(longest_stretch(&t, 0.2), [3, 7]);
    assert_eq!(longest_stretch(&[], 0.2), [0, 0]);
    assert!((rms_jerk(&[0.0, 0.2, 0.0], 0.2) - 1.0).abs() < 1e-12);
    assert_eq!(
        Strategy::parse_list("soft, int,int").unwrap(),
        vec![Strategy::Int, Strategy::Soft]
    );
    assert!(Strategy::parse_list("int,foo").is_err());
}
