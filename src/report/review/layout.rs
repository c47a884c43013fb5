//! The blueprint tab of a reviewed pair.

use crate::io::blueprint::{Container, Layout, View};

use super::ReviewPair;

/// The pair's tab of the blueprint; its plots show the pair's time range on `pair_time`
/// (s from `t0`).
pub(super) fn pair_tab(r: &ReviewPair, base: &str, t0: f64) -> Container {
    let s = &r.pair.samples;
    let (lo, hi) = match (s.t_s.first(), s.t_s.last()) {
        (Some(a), Some(b)) => (a - t0, b - t0),
        _ => (0.0, 0.0),
    };
    let pad = 0.02 * (hi - lo).max(1.0);
    let ts = |name: String, path: String| {
        View::time_series(name, path).time_axis_range(lo - pad, hi + pad)
    };
    let by = r.by;
    let other = if by == "w2" { "js" } else { "w2" };
    let unit = |score: &str| if score == "w2" { "m/s²" } else { "nats" };
    // Legends off: the titles and the key at the top of the info panel say what is drawn.
    let by_plot = ts(
        format!("{by} [{}], sampling score", unit(by)),
        format!("/{base}/{by}"),
    )
    .no_legend();
    let other_plot = ts(
        format!("{other} [{}]", unit(other)),
        format!("/{base}/{other}"),
    )
    .no_legend();
    Container::new(
        Layout::Vertical,
        vec![
            Container::new(
                Layout::Horizontal,
                vec![
                    ts("speed [m/s]".into(), format!("/{base}/speed"))
                        .no_legend()
                        .into(),
                    ts("gap [m]".into(), format!("/{base}/gap"))
                        .no_legend()
                        .into(),
                    ts("acceleration [m/s²]".into(), format!("/{base}/accel"))
                        .no_legend()
                        .into(),
                ],
            )
            .into(),
            Container::new(
                Layout::Horizontal,
                vec![
                    by_plot.into(),
                    other_plot.into(),
                    View::text_document("pair", format!("/{base}/info")).into(),
                ],
            )
            .into(),
            Container::new(
                Layout::Horizontal,
                vec![
                    // The viewer opens at the first time it loads, not at pair_time 0, so the
                    // intense moment gets a view of its own.
                    View::spatial_2d(
                        "top-down at the most intense frame (pair_time 0 s), follower frame [m]",
                        format!("/{base}/topdown"),
                    )
                    .visible_range("pair_time", 0.0, 0.0)
                    .into(),
                    View::spatial_2d(
                        "top-down at the time cursor, follower frame [m]",
                        format!("/{base}/topdown"),
                    )
                    .into(),
                ],
            )
            .into(),
        ],
    )
    .named(r.tab_name())
}
