//! A viewer blueprint for rerun 0.36 with view properties.
//!
//! Written by hand because the Rust builder of rerun 0.36 (`rerun::blueprint`) has no way to
//! set a view's properties (plot legend, time-axis range): its views keep them private. This
//! logs the same blueprint entities as that builder and as the Python SDK — `container/<id>`
//! (`ContainerBlueprint`), `view/<id>` (`ViewBlueprint`), `view/<id>/ViewContents`,
//! `view/<id>/<Property>`, `viewport` and `time_panel` — on a blueprint store of its own, then
//! sends it with an activation command, as `Blueprint::send` does.

use rerun::external::re_log_types::{BlueprintActivationCommand, RecordingId, StoreId};
use rerun::external::re_sdk_types::blueprint::archetypes as bp;
use rerun::external::re_sdk_types::blueprint::components as bpc;
use rerun::external::re_sdk_types::datatypes::{
    TimeInt, TimeRange, TimeRangeBoundary, VisibleTimeRange,
};
use rerun::external::re_sdk_types::{AsComponents, SerializedComponentBatch};
use rerun::log::LogMsg;
use rerun::{RecordingStream, RecordingStreamBuilder, RecordingStreamResult};

/// How a container lays out its children.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    Tabs,
    Horizontal,
    Vertical,
}

/// A container or a view.
pub enum Part {
    Container(Container),
    View(View),
}

/// A container of parts.
pub struct Container {
    layout: Layout,
    name: Option<String>,
    children: Vec<Part>,
    shares: Option<Vec<f32>>,
    active: Option<usize>,
}

impl Container {
    pub fn new(layout: Layout, children: Vec<Part>) -> Self {
        Container {
            layout,
            name: None,
            children,
            shares: None,
            active: None,
        }
    }

    /// The name shown on its tab and in the blueprint tree.
    pub fn named(mut self, name: impl Into<String>) -> Self {
        self.name = Some(name.into());
        self
    }

    /// Relative sizes of the children (columns of a horizontal, rows of a vertical container).
    pub fn shares(mut self, shares: Vec<f32>) -> Self {
        self.shares = Some(shares);
        self
    }

    /// The child shown first (tabs).
    pub fn active(mut self, child: usize) -> Self {
        self.active = Some(child);
        self
    }
}

impl From<Container> for Part {
    fn from(c: Container) -> Part {
        Part::Container(c)
    }
}

impl From<View> for Part {
    fn from(v: View) -> Part {
        Part::View(v)
    }
}

/// A view: its class, name, origin and properties.
pub struct View {
    class: &'static str,
    name: String,
    origin: String,
    props: Vec<(&'static str, Vec<SerializedComponentBatch>)>,
}

impl View {
    fn new(class: &'static str, name: impl Into<String>, origin: impl Into<String>) -> Self {
        View {
            class,
            name: name.into(),
            origin: origin.into(),
            props: Vec::new(),
        }
    }

    pub fn time_series(name: impl Into<String>, origin: impl Into<String>) -> Self {
        View::new("TimeSeries", name, origin)
    }

    pub fn spatial_2d(name: impl Into<String>, origin: impl Into<String>) -> Self {
        View::new("2D", name, origin)
    }

    pub fn text_document(name: impl Into<String>, origin: impl Into<String>) -> Self {
        View::new("TextDocument", name, origin)
    }

    pub fn bar_chart(name: impl Into<String>, origin: impl Into<String>) -> Self {
        View::new("BarChart", name, origin)
    }

    fn prop(mut self, name: &'static str, arch: &dyn AsComponents) -> Self {
        self.props.push((name, arch.as_serialized_batches()));
        self
    }

    /// Hides the plot legend (time series, bar chart).
    pub fn no_legend(self) -> Self {
        self.prop("PlotLegend", &bp::PlotLegend::new().with_visible(false))
    }

    /// The view shows the data of `[lo_s, hi_s]` on the duration timeline `timeline` (s)
    /// whatever the time cursor, instead of the latest data at the cursor.
    pub fn visible_range(self, timeline: &str, lo_s: f64, hi_s: f64) -> Self {
        let range = VisibleTimeRange {
            timeline: timeline.into(),
            range: TimeRange {
                start: TimeRangeBoundary::Absolute(ns(lo_s)),
                end: TimeRangeBoundary::Absolute(ns(hi_s)),
            },
        };
        self.prop(
            "VisibleTimeRanges",
            &bp::VisibleTimeRanges::new([bpc::VisibleTimeRange(range)]),
        )
    }

    /// The x axis of a time series shows `[lo_s, hi_s]` of a duration timeline, s.
    pub fn time_axis_range(self, lo_s: f64, hi_s: f64) -> Self {
        let range = TimeRange {
            start: TimeRangeBoundary::Absolute(ns(lo_s)),
            end: TimeRangeBoundary::Absolute(ns(hi_s)),
        };
        self.prop(
            "TimeAxis",
            &bp::TimeAxis::new().with_view_range(bpc::TimeRange(range)),
        )
    }
}

/// Seconds as a duration time, ns.
fn ns(s: f64) -> TimeInt {
    TimeInt((s * 1e9).round() as i64)
}

/// The time panel's state when the recording opens.
#[derive(Debug, Clone, Default)]
pub struct TimePanel {
    pub timeline: Option<String>,
    /// Paused (instead of following the newest data).
    pub paused: bool,
}

/// Ids of blueprint entities, in logging order: deterministic within one blueprint.
struct Ids(u128);

impl Ids {
    fn next(&mut self) -> uuid::Uuid {
        self.0 += 1;
        uuid::Uuid::from_u128(0xCF5C_A000_0000_4000_8000_0000_0000_0000 | self.0)
    }
}

/// Logs `part` and returns its blueprint path.
fn log_part(rec: &RecordingStream, ids: &mut Ids, part: &Part) -> RecordingStreamResult<String> {
    match part {
        Part::Container(c) => Ok(format!("container/{}", log_container(rec, ids, c)?)),
        Part::View(v) => {
            let path = format!("view/{}", ids.next());
            rec.log(
                format!("{path}/ViewContents"),
                &bp::ViewContents::new([bpc::QueryExpression("$origin/**".into())]),
            )?;
            rec.log(
                path.as_str(),
                &bp::ViewBlueprint::new(bpc::ViewClass(v.class.into()))
                    .with_display_name(rerun::components::Name(v.name.clone().into()))
                    .with_space_origin(v.origin.as_str()),
            )?;
            for (name, batches) in &v.props {
                rec.log_serialized_batches(format!("{path}/{name}"), false, batches.clone())?;
            }
            Ok(path)
        }
    }
}

/// Logs `c` and its children; returns its id.
fn log_container(
    rec: &RecordingStream,
    ids: &mut Ids,
    c: &Container,
) -> RecordingStreamResult<uuid::Uuid> {
    {
        {
            let id = ids.next();
            let mut children = Vec::with_capacity(c.children.len());
            for ch in &c.children {
                children.push(log_part(rec, ids, ch)?);
            }
            let kind = match c.layout {
                Layout::Tabs => bpc::ContainerKind::Tabs,
                Layout::Horizontal => bpc::ContainerKind::Horizontal,
                Layout::Vertical => bpc::ContainerKind::Vertical,
            };
            let mut arch = bp::ContainerBlueprint::new(kind).with_contents(
                children
                    .iter()
                    .map(|p| bpc::IncludedContent(p.as_str().into())),
            );
            if let Some(name) = &c.name {
                arch = arch.with_display_name(rerun::components::Name(name.clone().into()));
            }
            if let Some(sh) = &c.shares {
                arch = match c.layout {
                    Layout::Vertical => {
                        arch.with_row_shares(sh.iter().map(|&s| bpc::RowShare(s.into())))
                    }
                    _ => arch.with_col_shares(sh.iter().map(|&s| bpc::ColumnShare(s.into()))),
                };
            }
            if let Some(k) = c.active.and_then(|k| children.get(k)) {
                arch = arch.with_active_tab(bpc::ActiveTab(k.as_str().into()));
            }
            rec.log(format!("container/{id}"), &arch)?;
            Ok(id)
        }
    }
}

/// The blueprint's messages: `root` as the viewport's root container, no views added by the
/// viewer's heuristics, and `time` as the time panel.
fn messages(
    app: rerun::ApplicationId,
    root: &Container,
    time: &TimePanel,
) -> RecordingStreamResult<(StoreId, Vec<LogMsg>)> {
    let (rec, storage) = RecordingStreamBuilder::new(app)
        .recording_id(RecordingId::random())
        .blueprint()
        .memory()?;
    rec.set_time_sequence("blueprint", 0);
    let root_id = log_container(&rec, &mut Ids(0), root)?;
    rec.log(
        "viewport",
        &bp::ViewportBlueprint::new()
            .with_root_container(bpc::RootContainer(root_id.into()))
            .with_auto_layout(false)
            .with_auto_views(false),
    )?;
    let mut panel = bp::TimePanelBlueprint::new();
    if let Some(t) = &time.timeline {
        panel = panel.with_timeline(bpc::TimelineName(t.as_str().into()));
    }
    if time.paused {
        panel = panel.with_play_state(bpc::PlayState::Paused);
    }
    rec.log("time_panel", &panel)?;
    let msgs = storage.take();
    let id = msgs
        .iter()
        .find_map(|m| match m {
            LogMsg::SetStoreInfo(info) => Some(info.info.store_id.clone()),
            _ => None,
        })
        .expect("a memory stream starts with its store info");
    Ok((id, msgs))
}

/// Sends the blueprint of `root` and `time` on `rec`, activated and made the default.
pub fn send(
    rec: &RecordingStream,
    root: &Container,
    time: &TimePanel,
) -> RecordingStreamResult<()> {
    let app = rec
        .store_info()
        .map(|i| i.application_id().clone())
        .unwrap_or_else(|| "cf-scan".into());
    let (blueprint_id, msgs) = messages(app, root, time)?;
    rec.send_blueprint(
        msgs,
        BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}
