//! Reading one pair table: its column mapping, the mapped columns in metres, the rows grouped
//! into pair series, the source rate, the file's own dv/spacing checks, and the pairs split and
//! resampled to the output rate.

use std::collections::HashMap;
use std::path::Path;

use super::super::csv::{CsvTable, Kind, read_header};
use super::{
    ColumnCheck, ColumnMap, DV_TOLERANCE, Layout, LengthUnit, PairTableResult, PositionRef,
    SPACING_TOLERANCE, detect,
};
use crate::pairs::{ExtractOptions, Pair, Samples, SourceSummary};
use crate::{Error, Result};

/// One source series of a pair, in SI units, before splitting and resampling.
struct Series {
    key: String,
    recording: String,
    follower_id: Option<i64>,
    leader_id: Option<i64>,
    len_foll: Option<f64>,
    len_lead: Option<f64>,
    rows: Vec<usize>,
}

fn parse_id(s: &str) -> Option<i64> {
    let s = s.trim();
    s.parse::<i64>().ok().or_else(|| {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.fract() == 0.0)
            .map(|v| v as i64)
    })
}

/// Reads a pair table. `map` overrides layout detection, `length_unit` the unit of the mapping
/// or layout.
pub fn read(
    path: &Path,
    map: Option<&ColumnMap>,
    length_unit: Option<LengthUnit>,
    opts: &ExtractOptions,
) -> Result<PairTableResult> {
    let header = read_header(path)?;
    let (layout, map) = resolve_mapping(path, &header, map, length_unit)?;
    let (c, n) = load_columns(path, &header, &map)?;
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let series = group_series(&c, n, &stem);
    let mut summary = SourceSummary {
        source: path.display().to_string(),
        recording: if series.len() == 1 {
            series[0].recording.clone()
        } else {
            c.recs
                .as_ref()
                .map(|r| {
                    let mut u: Vec<&String> = r.iter().collect();
                    u.sort();
                    u.dedup();
                    u.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(",")
                })
                .unwrap_or_else(|| stem.clone())
        },
        layout: layout.name().into(),
        ..Default::default()
    };
    summary.declare(&["too_short"]);

    let rate = source_rate(path, &series, &c.t, opts, &mut summary)?;
    let checks = column_checks(&c, &map, n, &mut summary);
    let pairs = build_pairs(path, &c, &series, layout, &stem, rate, opts, &mut summary);
    summary.pairs = pairs.len();
    summary.frames = pairs.iter().map(|p| p.samples.len()).sum();
    Ok(PairTableResult {
        pairs,
        summary,
        checks,
    })
}

/// The mapped columns of a pair table, lengths, speeds and accelerations in metres; `None`
/// where the table does not have the field.
struct Columns {
    /// Time, s.
    t: Vec<f64>,
    frame_col: Option<Vec<f64>>,
    v_f: Vec<f64>,
    a_f: Vec<f64>,
    v_l: Vec<f64>,
    a_l: Option<Vec<Option<f64>>>,
    x_f: Option<Vec<f64>>,
    x_l: Option<Vec<f64>>,
    len_f: Option<Vec<f64>>,
    len_l: Option<Vec<f64>>,
    spacing: Option<Vec<f64>>,
    dv_file: Option<Vec<f64>>,
    lane: Option<Vec<String>>,
    keys: Option<Vec<String>>,
    recs: Option<Vec<String>>,
    fids: Option<Vec<String>>,
    lids: Option<Vec<String>>,
    position_ref: PositionRef,
}

impl Columns {
    /// The gap of row `i` from positions and lengths, if the table has positions.
    fn derived_gap(&self, i: usize) -> Option<f64> {
        let (xf, xl) = (self.x_f.as_ref()?[i], self.x_l.as_ref()?[i]);
        let len = match self.position_ref {
            PositionRef::Front => self.len_l.as_ref().map_or(0.0, |v| v[i]),
            PositionRef::Rear => self.len_f.as_ref().map_or(0.0, |v| v[i]),
        };
        Some(xl - xf - len)
    }

    /// The gap of row `i`: the file's spacing, else derived from positions.
    fn gap_of(&self, i: usize) -> f64 {
        match &self.spacing {
            Some(s) => s[i],
            None => self.derived_gap(i).expect("validated: positions present"),
        }
    }
}

/// The layout and column mapping of `path` (detected from `header` unless `map` is given), with
/// the mapping's length unit overridden by `length_unit`; an error if a mapped column is absent.
fn resolve_mapping(
    path: &Path,
    header: &[String],
    map: Option<&ColumnMap>,
    length_unit: Option<LengthUnit>,
) -> Result<(Layout, ColumnMap)> {
    let (layout, mut map) = match map {
        Some(m) => (Layout::Mapped, m.clone()),
        None => detect(header).ok_or_else(|| {
            Error::input(
                path,
                format!(
                    "unrecognised pair-table layout (columns: {}); it needs a column mapping \
                     (schemas/pair-table-mapping.md)",
                    crate::ingest::csv::quote_list(
                        &header.iter().map(String::as_str).collect::<Vec<_>>()
                    )
                ),
            )
        })?,
    };
    if let Some(u) = length_unit {
        map.length_unit = u;
    }
    if let Some(m) = map.problem() {
        return Err(Error::input(path, m));
    }
    for (field, col) in &map.columns {
        if !header.iter().any(|h| h == col) {
            return Err(Error::input(
                path,
                format!("missing column `{col}` (mapped to {field})"),
            ));
        }
    }
    Ok((layout, map))
}

/// Reads the mapped columns of `path` (lengths, speeds and accelerations in metres) and the
/// number of rows.
fn load_columns(path: &Path, header: &[String], map: &ColumnMap) -> Result<(Columns, usize)> {
    let str_fields = ["pair", "recording", "follower_id", "leader_id"];
    let kind_of = |c: &str| {
        let field = map
            .columns
            .iter()
            .find(|(_, v)| v.as_str() == c)
            .map(|(k, _)| k.as_str());
        match field {
            Some(f) if str_fields.contains(&f) => Kind::Str,
            Some("lane") => Kind::Str,
            Some(_) => Kind::F64,
            None => Kind::Str,
        }
    };
    let mut project: Vec<String> = map.columns.values().cloned().collect();
    project.sort();
    project.dedup();
    let table = CsvTable::read(path, header, kind_of, Some(&project))?;
    if table.rows() == 0 {
        return Err(Error::input(path, "the table has a header but no rows"));
    }
    let unit = map.length_unit.to_m();
    let num = |field: &str, scale: f64| -> Result<Option<Vec<f64>>> {
        match map.col(field) {
            None => Ok(None),
            Some(c) => Ok(Some(table.f64(c)?.into_iter().map(|v| v * scale).collect())),
        }
    };
    let opt_num = |field: &str, scale: f64| -> Result<Option<Vec<Option<f64>>>> {
        match map.col(field) {
            None => Ok(None),
            Some(c) => {
                let ca = table
                    .df
                    .column(c)
                    .and_then(|s| s.f64().cloned())
                    .map_err(|e| Error::input(path, format!("column `{c}`: {e}")))?;
                Ok(Some(ca.iter().map(|v| v.map(|x| x * scale)).collect()))
            }
        }
    };
    let strs = |field: &str| -> Result<Option<Vec<String>>> {
        map.col(field).map(|c| table.str(c)).transpose()
    };
    let t: Vec<f64> = match (num("t", 1.0)?, num("frame", 1.0)?) {
        (Some(t), _) => t,
        (None, Some(f)) => {
            let fr = map.frame_rate_hz.expect("validated");
            f.into_iter().map(|x| x / fr).collect()
        }
        (None, None) => unreachable!("validated"),
    };
    let frame_col = num("frame", 1.0)?;
    let v_f = num("v_follower", unit)?.expect("validated");
    let a_f = num("a_follower", unit)?.expect("validated");
    let v_l = num("v_leader", unit)?.expect("validated");
    let a_l = opt_num("a_leader", unit)?;
    let x_f = num("x_follower", unit)?;
    let x_l = num("x_leader", unit)?;
    let len_f = num("follower_length", unit)?;
    let len_l = num("leader_length", unit)?;
    let spacing = num("spacing", unit)?;
    let dv_file = num("dv", unit)?;
    let lane = strs("lane")?;
    let keys = strs("pair")?;
    let recs = strs("recording")?;
    let fids = strs("follower_id")?;
    let lids = strs("leader_id")?;
    Ok((
        Columns {
            t,
            frame_col,
            v_f,
            a_f,
            v_l,
            a_l,
            x_f,
            x_l,
            len_f,
            len_l,
            spacing,
            dv_file,
            lane,
            keys,
            recs,
            fids,
            lids,
            position_ref: map.position_ref,
        },
        table.rows(),
    ))
}

/// Rows grouped into series by pair key, in order of first appearance.
fn group_series(c: &Columns, n: usize, stem: &str) -> Vec<Series> {
    let mut series: Vec<Series> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    for i in 0..n {
        let key = c.keys.as_ref().map(|k| k[i].clone()).unwrap_or_default();
        let j = *index.entry(key.clone()).or_insert_with(|| {
            series.push(Series {
                key,
                recording: c
                    .recs
                    .as_ref()
                    .map(|r| r[i].clone())
                    .unwrap_or_else(|| stem.to_string()),
                follower_id: c.fids.as_ref().and_then(|f| parse_id(&f[i])),
                leader_id: c.lids.as_ref().and_then(|l| parse_id(&l[i])),
                len_foll: c.len_f.as_ref().map(|v| v[i]),
                len_lead: c.len_l.as_ref().map(|v| v[i]),
                rows: Vec::new(),
            });
            series.len() - 1
        });
        series[j].rows.push(i);
    }

    series
}

/// The source period (median time step over the whole file, s) and rate, and the stride to
/// the output rate (None: linear interpolation); notes go into `summary`.
fn source_rate(
    path: &Path,
    series: &[Series],
    t: &[f64],
    opts: &ExtractOptions,
    summary: &mut SourceSummary,
) -> Result<(f64, f64, Option<usize>)> {
    let mut dts: Vec<f64> = Vec::new();
    for s in series {
        for w in s.rows.windows(2) {
            let dt = t[w[1]] - t[w[0]];
            if dt.is_nan() || dt <= 0.0 {
                return Err(Error::input(
                    path,
                    format!(
                        "time column is not increasing at line {} (pair `{}`: {} then {})",
                        w[1] + 2,
                        s.key,
                        t[w[0]],
                        t[w[1]]
                    ),
                ));
            }
            dts.push(dt);
        }
    }
    if dts.is_empty() {
        return Err(Error::input(
            path,
            "every pair has a single sample; no rate can be detected",
        ));
    }
    dts.sort_by(f64::total_cmp);
    let dt_src = dts[dts.len() / 2];
    let src_rate = 1.0 / dt_src;
    summary.source_rate_hz = (src_rate * 1000.0).round() / 1000.0;
    let ratio = src_rate / opts.rate_hz;
    let stride =
        if (ratio - ratio.round()).abs() < 0.01 * ratio.round().max(1.0) && ratio.round() >= 1.0 {
            Some(ratio.round() as usize)
        } else if ratio > 1.0 {
            summary.notes.push(format!(
                "source rate {src_rate:.3} Hz is not a multiple of {} Hz: linear interpolation",
                opts.rate_hz
            ));
            None
        } else {
            return Err(Error::input(
                path,
                format!(
                    "source rate {src_rate:.3} Hz is below the output rate {} Hz (no upsampling)",
                    opts.rate_hz
                ),
            ));
        };

    Ok((dt_src, src_rate, stride))
}

/// Consistency of the file's own dv and spacing with speeds and positions; notes go into
/// `summary`.
fn column_checks(
    cols: &Columns,
    map: &ColumnMap,
    n: usize,
    summary: &mut SourceSummary,
) -> Vec<ColumnCheck> {
    let mut checks = Vec::new();
    if let Some(dvf) = &cols.dv_file {
        let mut c = ColumnCheck::new("dv", "v_follower - v_leader", DV_TOLERANCE);
        let mut opposite = ColumnCheck::new("dv", "v_leader - v_follower", DV_TOLERANCE);
        for i in 0..n {
            c.add(dvf[i], cols.v_f[i] - cols.v_l[i]);
            opposite.add(dvf[i], cols.v_l[i] - cols.v_f[i]);
        }
        c.finish();
        opposite.finish();
        if c.over_tolerance > 0 && opposite.over_tolerance < c.over_tolerance / 10 {
            summary.notes.push(
                "the file's dv is v_leader - v_follower (opposite sign); cf-scan uses dv = v_follower - v_leader".into(),
            );
        }
        summary.notes.push(c.note());
        checks.push(c);
    }
    let positions = cols.x_f.is_some() && cols.x_l.is_some();
    if let (Some(sp), true) = (&cols.spacing, positions) {
        let what = match map.position_ref {
            PositionRef::Front => "x_leader - x_follower - leader_length",
            PositionRef::Rear => "x_leader - x_follower - follower_length",
        };
        let mut c = ColumnCheck::new("spacing", what, SPACING_TOLERANCE);
        for (i, &s) in sp.iter().enumerate() {
            if let Some(g) = cols.derived_gap(i) {
                c.add(s, g);
            }
        }
        c.finish();
        summary.notes.push(c.note());
        checks.push(c);
    }
    if cols.spacing.is_some() {
        summary
            .notes
            .push("gap taken from the file's spacing column".into());
    } else {
        summary
            .notes
            .push("gap derived from positions and lengths".into());
    }
    if map.length_unit == LengthUnit::Ft {
        summary
            .notes
            .push("converted from feet (1 ft = 0.3048 m)".into());
    }

    checks
}

/// The pairs of every series: split at non-finite values, non-positive gaps and time gaps,
/// resampled to the output rate; counts and notes go into `summary`.
#[allow(clippy::too_many_arguments)]
fn build_pairs(
    path: &Path,
    c: &Columns,
    series: &[Series],
    layout: Layout,
    stem: &str,
    (dt_src, src_rate, stride): (f64, f64, Option<usize>),
    opts: &ExtractOptions,
    summary: &mut SourceSummary,
) -> Vec<Pair> {
    let mut dropped_non_finite = 0usize;
    let mut dropped_gap = 0usize;
    let mut splits_time = 0usize;
    let min_src = (opts.min_duration_s * src_rate).round().max(1.0) as usize;
    let mut pairs = Vec::new();
    for s in series {
        // Split into runs of valid samples without time gaps.
        let mut runs: Vec<Vec<usize>> = Vec::new();
        let mut cur: Vec<usize> = Vec::new();
        for &i in &s.rows {
            let finite = [c.t[i], c.v_f[i], c.a_f[i], c.v_l[i], c.gap_of(i)]
                .iter()
                .all(|v| v.is_finite())
                && c.a_l
                    .as_ref()
                    .is_none_or(|a| a[i].is_none_or(f64::is_finite));
            let ok = finite && c.gap_of(i) > 0.0;
            if !finite {
                dropped_non_finite += 1;
            } else if !ok {
                dropped_gap += 1;
            }
            let gap_in_time = cur.last().is_some_and(|&p| c.t[i] - c.t[p] > 1.5 * dt_src);
            if (!ok || gap_in_time) && !cur.is_empty() {
                if ok {
                    splits_time += 1;
                }
                runs.push(std::mem::take(&mut cur));
            }
            if ok {
                cur.push(i);
            }
        }
        if !cur.is_empty() {
            runs.push(cur);
        }
        for (k, run) in runs.into_iter().enumerate() {
            summary.candidates += 1;
            if run.len() < min_src {
                summary.remove("too_short");
                continue;
            }
            let samples = resample(
                &run,
                stride,
                opts.rate_hz,
                &c.t,
                |i, out: &mut Samples, w: Option<(usize, f64)>| {
                    let lerp = |v: &[f64]| match w {
                        None => v[i],
                        Some((j, f)) => v[i] + f * (v[j] - v[i]),
                    };
                    out.frame
                        .push(c.frame_col.as_ref().map_or(i as i64, |f| f[i] as i64));
                    let vf = lerp(&c.v_f);
                    let vl = lerp(&c.v_l);
                    out.v_foll.push(vf);
                    out.a_foll.push(lerp(&c.a_f));
                    out.v_lead.push(vl);
                    out.a_lead.push(c.a_l.as_ref().and_then(|a| match w {
                        None => a[i],
                        Some((j, f)) => Some(a[i]? + f * (a[j]? - a[i]?)),
                    }));
                    out.dv.push(vf - vl);
                    let g = match w {
                        None => c.gap_of(i),
                        Some((j, f)) => c.gap_of(i) + f * (c.gap_of(j) - c.gap_of(i)),
                    };
                    out.gap.push(g);
                    out.lane.push(c.lane.as_ref().and_then(|l| parse_id(&l[i])));
                },
            );
            let pair_id = match layout {
                Layout::HighdPairsLong => format!(
                    "highd:{}:f{}-l{}:{k}",
                    s.recording,
                    s.follower_id.map_or("?".into(), |v| v.to_string()),
                    s.leader_id.map_or("?".into(), |v| v.to_string())
                ),
                _ if c.keys.is_some() => format!("{stem}:{}:{k}", s.key),
                _ => format!("{stem}:{k}"),
            };
            pairs.push(Pair {
                pair_id,
                source: path.display().to_string(),
                recording: s.recording.clone(),
                follower_id: s.follower_id,
                leader_id: s.leader_id,
                len_foll: s.len_foll,
                len_lead: s.len_lead,
                samples,
            });
        }
    }
    if dropped_non_finite > 0 {
        summary.notes.push(format!(
            "{dropped_non_finite} samples with non-finite values dropped (pairs split there)"
        ));
    }
    if dropped_gap > 0 {
        summary.notes.push(format!(
            "{dropped_gap} samples with gap <= 0 dropped (pairs split there)"
        ));
    }
    if splits_time > 0 {
        summary.notes.push(format!(
            "{splits_time} pairs split at time gaps longer than 1.5 sample periods"
        ));
    }
    pairs
}

/// Resamples one run of source rows: exact striding when `stride` is given, otherwise linear
/// interpolation onto a grid of `rate_hz` from the first sample. `push(i, out, w)` appends the
/// values at source row `i`, or between `i` and `w.0` with weight `w.1`.
fn resample(
    run: &[usize],
    stride: Option<usize>,
    rate_hz: f64,
    t: &[f64],
    mut push: impl FnMut(usize, &mut Samples, Option<(usize, f64)>),
) -> Samples {
    let mut out = Samples::default();
    match stride {
        Some(s) => {
            for &i in run.iter().step_by(s) {
                out.t_s.push(t[i]);
                push(i, &mut out, None);
            }
        }
        None => {
            let t0 = t[run[0]];
            let t_end = t[*run.last().expect("non-empty run")];
            let mut j = 0;
            let mut k = 0usize;
            loop {
                let tk = t0 + k as f64 / rate_hz;
                if tk > t_end + 1e-9 {
                    break;
                }
                while j + 1 < run.len() && t[run[j + 1]] <= tk {
                    j += 1;
                }
                let i = run[j];
                out.t_s.push(tk);
                if j + 1 < run.len() && tk > t[i] {
                    let n = run[j + 1];
                    push(i, &mut out, Some((n, (tk - t[i]) / (t[n] - t[i]))));
                } else {
                    push(i, &mut out, None);
                }
                k += 1;
            }
        }
    }
    out
}
