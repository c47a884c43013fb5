//! Processed pair tables: layouts, resampling, units and consistency checks.

use cf_scan::ingest::pair_table::{self, ColumnMap, LengthUnit};
use cf_scan::pairs::ExtractOptions;

const HEADER: &str =
    "t,x_follower,v_follower,a_follower,x_leader,v_leader,a_leader,leader_length,spacing,dv\n";

/// A pair-per-file table at `hz` for `secs` seconds with linear speeds, as NGSIM-style extracts.
fn table(hz: f64, secs: f64) -> String {
    let mut s = HEADER.to_string();
    let n = (secs * hz).round() as usize;
    for k in 0..n {
        let t = 1.0 + k as f64 / hz;
        let vf = 10.0 + 0.5 * (t - 1.0);
        let vl = 9.0 + 0.25 * (t - 1.0);
        let xf = 100.0 + 2.0 * (t - 1.0);
        let xl = xf + 25.0 + 0.1 * (t - 1.0);
        s += &format!(
            "{t},{xf},{vf},0.5,{xl},{vl},0.25,4.5,{},{}\n",
            xl - xf - 4.5,
            vf - vl
        );
    }
    s
}

fn opts() -> ExtractOptions {
    ExtractOptions {
        min_duration_s: 5.0,
        ..Default::default()
    }
}

#[test]
fn integer_ratio_is_strided() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("pair10.csv");
    std::fs::write(&p, table(10.0, 30.0)).unwrap();
    let r = pair_table::read(&p, None, None, &opts()).unwrap();
    assert_eq!(r.summary.layout, "pair-per-file");
    assert_eq!(r.summary.source_rate_hz, 10.0);
    assert_eq!(r.pairs.len(), 1);
    let s = &r.pairs[0].samples;
    assert_eq!(s.len(), 150);
    assert_eq!(&s.frame[..3], &[0, 2, 4]);
    assert!((s.t_s[1] - s.t_s[0] - 0.2).abs() < 1e-9);
    assert_eq!(r.pairs[0].pair_id, "pair10:0");
    // dv and spacing agree with speeds and positions.
    assert!(
        r.checks
            .iter()
            .all(|c| c.over_tolerance == 0 && c.samples == 300)
    );
    assert!((s.gap[0] - 20.5).abs() < 1e-9);
}

#[test]
fn other_ratios_are_interpolated() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("pair12.csv");
    std::fs::write(&p, table(12.0, 30.0)).unwrap();
    let r = pair_table::read(&p, None, None, &opts()).unwrap();
    assert!(r.summary.notes.iter().any(|n| n.contains("interpolation")));
    let s = &r.pairs[0].samples;
    for i in 0..s.len() {
        let t = s.t_s[i] - 1.0;
        assert!((t - 0.2 * i as f64).abs() < 1e-9);
        // Linear signals are reproduced exactly by linear interpolation.
        assert!((s.v_foll[i] - (10.0 + 0.5 * t)).abs() < 1e-9, "{i}");
        assert!((s.v_lead[i] - (9.0 + 0.25 * t)).abs() < 1e-9);
        assert!((s.gap[i] - (20.5 + 0.1 * t)).abs() < 1e-9);
        assert!((s.dv[i] - (s.v_foll[i] - s.v_lead[i])).abs() < 1e-12);
    }
}

#[test]
fn feet_are_converted() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("ft.csv");
    std::fs::write(&p, table(10.0, 30.0)).unwrap();
    let r = pair_table::read(&p, None, Some(LengthUnit::Ft), &opts()).unwrap();
    let s = &r.pairs[0].samples;
    assert!((s.v_foll[0] - 10.0 * 0.3048).abs() < 1e-12);
    assert!((s.gap[0] - 20.5 * 0.3048).abs() < 1e-12);
    assert!((s.a_foll[0] - 0.5 * 0.3048).abs() < 1e-12);
}

#[test]
fn mapped_layout_with_pair_ids_and_time_gaps() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("ngsim_like.csv");
    // Two pairs in one long table; pair B has a 2 s hole in time; dv has the opposite sign.
    let mut s = String::from("Vehicle_ID,Time_s,Spd_F,Acc_F,Spd_L,Gap_m,DV\n");
    for k in 0..100 {
        let t = k as f64 * 0.2;
        s += &format!("A,{t},12,0.1,11,30,-1\n");
    }
    for k in 0..100 {
        if (40..50).contains(&k) {
            continue;
        }
        let t = k as f64 * 0.2;
        s += &format!("B,{t},8,0,8.5,12,0.5\n");
    }
    std::fs::write(&p, s).unwrap();
    let mut m = ColumnMap::default();
    for (k, v) in [
        ("pair", "Vehicle_ID"),
        ("t", "Time_s"),
        ("v_follower", "Spd_F"),
        ("a_follower", "Acc_F"),
        ("v_leader", "Spd_L"),
        ("spacing", "Gap_m"),
        ("dv", "DV"),
    ] {
        m.columns.insert(k.into(), v.into());
    }
    let o = ExtractOptions {
        min_duration_s: 5.0,
        ..Default::default()
    };
    let r = pair_table::read(&p, Some(&m), None, &o).unwrap();
    let ids: Vec<&str> = r.pairs.iter().map(|p| p.pair_id.as_str()).collect();
    assert_eq!(ids, ["ngsim_like:A:0", "ngsim_like:B:0", "ngsim_like:B:1"]);
    assert!(
        r.summary.notes.iter().any(|n| n.contains("opposite sign")),
        "{:?}",
        r.summary.notes
    );
    // cf-scan's own convention: dv = v_follower - v_leader.
    assert!(
        r.pairs[0]
            .samples
            .dv
            .iter()
            .all(|d| (d - 1.0).abs() < 1e-12)
    );
    assert!(
        r.pairs
            .iter()
            .all(|p| p.samples.a_lead.iter().all(Option::is_none))
    );
}

#[test]
fn highd_long_table_gets_highd_pair_ids() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("pairs_long.csv");
    let mut s = String::from(
        "recording,pair_No,id_Foll,class_foll_cached,frame,precedingId,xFoll,vFoll,aFoll,lenFoll,xLeader,vLeader,aLeader,dv,s\n",
    );
    for k in 0..60 {
        let f = 72 + 5 * k;
        let xf = -410.0 + 2.6 * k as f64 * 0.2 * 5.0;
        let xl = xf + 29.0;
        s += &format!(
            "26,212,94,Car,{f},86,{xf},13,0,5,{xl},13,0,0,{}\n",
            xl - xf - 5.0
        );
    }
    std::fs::write(&p, s).unwrap();
    let r = pair_table::read(&p, None, None, &opts()).unwrap();
    assert_eq!(r.summary.layout, "highd-pairs-long");
    assert_eq!(r.summary.source_rate_hz, 5.0);
    assert_eq!(r.pairs[0].pair_id, "highd:26:f94-l86:0");
    assert_eq!(r.pairs[0].samples.frame[1], 77);
    assert!((r.pairs[0].samples.t_s[0] - 72.0 / 25.0).abs() < 1e-12);
    assert!((r.pairs[0].samples.gap[0] - 24.0).abs() < 1e-9);
}
