//! The review's text documents: each pair's info panel and the index of reviewed pairs.

use crate::pairs::quality::Severity;
use crate::sample::{Kind, fmt_pct};

use super::{ReviewPair, Reviewed};

/// The pair's info document: why it is reviewed, its source, subsets and flags.
pub(super) fn info_markdown(r: &ReviewPair, peak: Option<(usize, f64)>) -> String {
    let s = &r.pair.samples;
    let by = r.by;
    let mut key = String::from(
        "**key**: blue follower, orange leader; `pair_time` 0 = the most intense frame",
    );
    for kind in Kind::ALL {
        if let Some(m) = r.tightest(kind) {
            let (shape, what) = match kind {
                Kind::Interactive => ("▲ red", format!("top {} %", fmt_pct(m.pct))),
                Kind::NonInteractive => ("▼ blue", format!("bottom {} %", fmt_pct(m.pct))),
                Kind::Random => ("● grey", format!("random {} %", fmt_pct(2.0 * m.pct))),
            };
            let line = if m.threshold.is_some() {
                " (line: threshold)"
            } else {
                ""
            };
            key.push_str(&format!("; {by} {shape}: {what}{line}"));
        }
    }
    if !r.flags.is_empty() {
        key.push_str("; × black: data-quality flag");
    }
    let mut md = format!(
        "{key}\n\n# {}\n\n- reviewed: {}\n- source: `{}`\n- recording: {}\n- follower id: {}, leader id: {}\n- {} samples, {:.1} s; {} scored frames\n",
        r.pair.pair_id,
        r.why.describe(),
        r.pair.source,
        r.pair.recording,
        r.pair.follower_id.map_or("-".into(), |v| v.to_string()),
        r.pair.leader_id.map_or("-".into(), |v| v.to_string()),
        s.len(),
        s.duration_s(),
        r.scored.len(),
    );
    match peak {
        Some((i, v)) => md.push_str(&format!(
            "- most intense frame: {by} = {v:.4} at {:.2} s on `recording_time` (frame {}); `pair_time` is s from it\n",
            s.t_s[i], s.frame[i]
        )),
        None => md.push_str(&format!(
            "- no scored frame; `pair_time` is s from the first sample ({:.2} s on `recording_time`)\n",
            s.t_s.first().copied().unwrap_or(0.0)
        )),
    }
    md.push_str("\n## subsets (frames of this pair)\n\n");
    for m in &r.marks {
        let th = m
            .threshold
            .map(|t| {
                let op = if m.kind == Kind::Interactive {
                    "≥"
                } else {
                    "≤"
                };
                format!(", {by} {op} {t:.4}")
            })
            .unwrap_or_default();
        md.push_str(&format!("- `{}`: {}{th}\n", m.subset, m.samples.len()));
    }
    md.push_str("\n## data-quality flags\n\n");
    if r.flags.is_empty() {
        md.push_str("none\n");
    }
    for f in r.flags {
        md.push_str(&format!("- {}\n", f.describe()));
    }
    md
}

/// The pair's line of the review index.
pub(super) fn index_line(r: &ReviewPair, base: &str, peak: Option<(usize, f64)>) -> String {
    let s = &r.pair.samples;
    let range = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        format!("{lo:.1}–{hi:.1}")
    };
    let peak = peak.map_or("-".into(), |(i, v)| format!("{v:.3} at {:.1} s", s.t_s[i]));
    let worst = r.flags.iter().map(|f| f.severity).min();
    let flags = match worst {
        None => String::new(),
        Some(Severity::Implausible) => "⚠ implausible".to_string(),
        Some(Severity::Emergency) => "⚠ emergency".to_string(),
    };
    format!(
        "| {} | `{}` | {:.4} | {flags} | {peak} | {:.0} | {} | {} | [{base}](recording://{base}) |",
        r.why.tag(),
        r.pair.pair_id,
        r.why.mean(),
        s.duration_s(),
        range(&s.v_foll),
        range(&s.v_lead),
    )
}

/// The review index: the reviewed pairs in tab order.
pub(super) fn index_markdown(reviewed: &[Reviewed]) -> String {
    let by_hint = "#N: N-th most interactive by mean score; RN: N-th random pair";
    let mut md = format!(
        "# reviewed pairs\n\n{} pairs, in tab order ({by_hint}). Peak: the most intense frame (at `pair_time` = 0 in the pair's tab; time on `recording_time`). ⚠: data-quality flags (see the pair's info). A click on an entity selects it.\n\n| tab | pair | mean score | flags | peak | duration [s] | v_foll [m/s] | v_lead [m/s] | entity |\n|---|---|---|---|---|---|---|---|---|\n",
        reviewed.len()
    );
    for r in reviewed {
        md.push_str(&r.line);
        md.push('\n');
    }
    md
}
