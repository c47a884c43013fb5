//! Where the car-following quantities sit in ROS messages: a [`Layout`] per role (ego pose,
//! ego acceleration, tracked objects) as field paths, built in for the standard types and
//! given in the mapping file for others; compiled against a channel's schema so that a missing
//! field is one clear error per channel, not one per message.

use std::collections::BTreeMap;

use super::schema::{Schema, Ty};
use super::wire::{Decoded, Need, Val};

/// What a channel carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// Ego pose and velocity (nav_msgs/Odometry).
    Ego,
    /// Ego acceleration (sensor_msgs/Imu, geometry_msgs/AccelStamped, ...).
    Accel,
    /// Tracked or detected objects.
    Objects,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Ego => "ego",
            Role::Accel => "ego acceleration",
            Role::Objects => "objects",
        }
    }
}

/// How class labels map onto leader classes.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Classes {
    /// autoware_perception_msgs/ObjectClassification labels.
    Autoware,
    /// derived_object_msgs/Object CLASSIFICATION_* constants.
    DerivedObjectMsgs,
    /// Class names (vision_msgs `class_id`): car, truck, bus, pedestrian, bicycle, ...
    Names,
    /// Label (as text) → `vehicle`, `cyclist`, `pedestrian` or `unknown`.
    Map(BTreeMap<String, String>),
}

/// The leader classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Class {
    Vehicle,
    Cyclist,
    Pedestrian,
    Unknown,
}

impl Class {
    pub fn parse(s: &str) -> Option<Class> {
        Some(match s {
            "vehicle" => Class::Vehicle,
            "cyclist" => Class::Cyclist,
            "pedestrian" => Class::Pedestrian,
            "unknown" => Class::Unknown,
            _ => return None,
        })
    }
    fn from_name(s: &str) -> Class {
        let s = s.to_ascii_lowercase();
        match s.as_str() {
            "car"
            | "truck"
            | "bus"
            | "van"
            | "vehicle"
            | "trailer"
            | "motorcycle"
            | "motorbike"
            | "emergency_vehicle"
            | "construction_vehicle" => Class::Vehicle,
            "bicycle" | "bike" | "cyclist" => Class::Cyclist,
            "pedestrian" | "person" | "walker" => Class::Pedestrian,
            _ => Class::Unknown,
        }
    }
}

impl Classes {
    fn class(&self, label: &Val) -> Class {
        let num = label.as_i64();
        match self {
            // UNKNOWN 0, CAR 1, TRUCK 2, BUS 3, TRAILER 4, MOTORCYCLE 5, BICYCLE 6, PEDESTRIAN 7.
            Classes::Autoware => match num {
                Some(1..=5) => Class::Vehicle,
                Some(6) => Class::Cyclist,
                Some(7) => Class::Pedestrian,
                _ => Class::Unknown,
            },
            // UNKNOWN 0..3, PEDESTRIAN 4, BIKE 5, CAR 6, TRUCK 7, MOTORCYCLE 8, OTHER_VEHICLE 9.
            Classes::DerivedObjectMsgs => match num {
                Some(6..=9) => Class::Vehicle,
                Some(5) => Class::Cyclist,
                Some(4) => Class::Pedestrian,
                _ => Class::Unknown,
            },
            Classes::Names => match label {
                Val::S(s) => Class::from_name(s),
                _ => Class::Unknown,
            },
            Classes::Map(m) => {
                let key = match label {
                    Val::S(s) => s.to_string(),
                    other => other.as_i64().map(|x| x.to_string()).unwrap_or_default(),
                };
                m.get(&key)
                    .and_then(|c| Class::parse(c))
                    .unwrap_or(Class::Unknown)
            }
        }
    }
}

/// The frame an object's velocity and acceleration are given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocityFrame {
    /// The object's own frame (x along its heading): Autoware.
    Object,
    /// The message header's frame.
    Header,
}

/// Field paths of an ego-pose message (`.`-separated names; `[k]` picks an array element).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoLayout {
    pub stamp: String,
    pub frame_id: String,
    #[serde(default)]
    pub child_frame_id: Option<String>,
    pub position: String,
    pub orientation: String,
    /// Speed along the ego's heading, m/s.
    pub speed: String,
    /// Yaw rate, rad/s (counter-clockwise positive).
    #[serde(default)]
    pub yaw_rate: Option<String>,
}

/// Field paths of an acceleration message.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelLayout {
    pub stamp: String,
    /// Longitudinal acceleration, m/s².
    pub accel: String,
}

/// Field paths of an object-list message; the object paths are relative to one list element.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectsLayout {
    pub stamp: String,
    pub frame_id: String,
    pub list: String,
    pub id: String,
    /// The class label, or with `class_list` the label inside each hypothesis.
    pub class: String,
    /// A list of (label, probability) hypotheses: the most probable is used.
    #[serde(default)]
    pub class_list: Option<String>,
    #[serde(default)]
    pub class_probability: Option<String>,
    pub classes: Classes,
    pub position: String,
    #[serde(default)]
    pub orientation: Option<String>,
    /// Velocity (a vector: `.x`, `.y` are read); absent: differenced from the gap.
    #[serde(default)]
    pub velocity: Option<String>,
    #[serde(default)]
    pub acceleration: Option<String>,
    pub velocity_frame: VelocityFrame,
    /// Length along the object's heading, m (a vector's `.x`, or an array's element).
    pub length: String,
    #[serde(default)]
    pub width: Option<String>,
}

/// A built-in or mapped layout for one role.
#[derive(Debug, Clone, PartialEq)]
pub enum Layout {
    Ego(EgoLayout),
    Accel(AccelLayout),
    Objects(ObjectsLayout),
}

impl Layout {
    pub fn role(&self) -> Role {
        match self {
            Layout::Ego(_) => Role::Ego,
            Layout::Accel(_) => Role::Accel,
            Layout::Objects(_) => Role::Objects,
        }
    }
}

fn s(x: &str) -> String {
    x.to_string()
}

/// The standard message types cf-scan reads without a mapping (ROS 2 `pkg/msg/Type` and ROS 1
/// `pkg/Type` names both match).
pub fn builtin(type_name: &str) -> Option<Layout> {
    let t = super::schema::normalise(type_name);
    Some(match t.as_str() {
        "nav_msgs/Odometry" => Layout::Ego(EgoLayout {
            stamp: s("header.stamp"),
            frame_id: s("header.frame_id"),
            child_frame_id: Some(s("child_frame_id")),
            position: s("pose.pose.position"),
            orientation: s("pose.pose.orientation"),
            speed: s("twist.twist.linear.x"),
            yaw_rate: Some(s("twist.twist.angular.z")),
        }),
        "sensor_msgs/Imu" => Layout::Accel(AccelLayout {
            stamp: s("header.stamp"),
            accel: s("linear_acceleration.x"),
        }),
        "geometry_msgs/AccelStamped" => Layout::Accel(AccelLayout {
            stamp: s("header.stamp"),
            accel: s("accel.linear.x"),
        }),
        "geometry_msgs/AccelWithCovarianceStamped" => Layout::Accel(AccelLayout {
            stamp: s("header.stamp"),
            accel: s("accel.accel.linear.x"),
        }),
        "autoware_perception_msgs/TrackedObjects"
        | "autoware_auto_perception_msgs/TrackedObjects" => Layout::Objects(autoware(
            "kinematics.pose_with_covariance",
            "kinematics.twist_with_covariance",
            "kinematics.acceleration_with_covariance",
        )),
        "autoware_perception_msgs/PredictedObjects"
        | "autoware_auto_perception_msgs/PredictedObjects" => Layout::Objects(autoware(
            "kinematics.initial_pose_with_covariance",
            "kinematics.initial_twist_with_covariance",
            "kinematics.initial_acceleration_with_covariance",
        )),
        "derived_object_msgs/ObjectArray" => Layout::Objects(ObjectsLayout {
            stamp: s("header.stamp"),
            frame_id: s("header.frame_id"),
            list: s("objects"),
            id: s("id"),
            class: s("classification"),
            class_list: None,
            class_probability: None,
            classes: Classes::DerivedObjectMsgs,
            position: s("pose.position"),
            orientation: Some(s("pose.orientation")),
            velocity: Some(s("twist.linear")),
            acceleration: Some(s("accel.linear")),
            // The CARLA ROS bridge fills twist and accel in the header frame (map).
            velocity_frame: VelocityFrame::Header,
            length: s("shape.dimensions[0]"),
            width: Some(s("shape.dimensions[1]")),
        }),
        "vision_msgs/Detection3DArray" => Layout::Objects(ObjectsLayout {
            stamp: s("header.stamp"),
            frame_id: s("header.frame_id"),
            list: s("detections"),
            id: s("id"),
            class: s("hypothesis.class_id"),
            class_list: Some(s("results")),
            class_probability: Some(s("hypothesis.score")),
            classes: Classes::Names,
            position: s("bbox.center.position"),
            orientation: Some(s("bbox.center.orientation")),
            velocity: None,
            acceleration: None,
            velocity_frame: VelocityFrame::Header,
            length: s("bbox.size.x"),
            width: Some(s("bbox.size.y")),
        }),
        _ => return None,
    })
}

fn autoware(pose: &str, twist: &str, accel: &str) -> ObjectsLayout {
    ObjectsLayout {
        stamp: s("header.stamp"),
        frame_id: s("header.frame_id"),
        list: s("objects"),
        id: s("object_id.uuid"),
        class: s("label"),
        class_list: Some(s("classification")),
        class_probability: Some(s("probability")),
        classes: Classes::Autoware,
        position: format!("{pose}.pose.position"),
        orientation: Some(format!("{pose}.pose.orientation")),
        velocity: Some(format!("{twist}.twist.linear")),
        acceleration: Some(format!("{accel}.accel.linear")),
        velocity_frame: VelocityFrame::Object,
        length: s("shape.dimensions.x"),
        width: Some(s("shape.dimensions.y")),
    }
}

/// One step of a compiled path.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    Field(usize),
    Index(usize),
}

/// A field path resolved against a schema.
#[derive(Debug, Clone, PartialEq)]
pub struct Path(Vec<Step>);

impl Path {
    /// Resolves `path` from struct `t` (or from an array element type `ty`).
    pub fn resolve(schema: &Schema, t: usize, path: &str) -> Result<(Path, Ty), String> {
        let mut steps = Vec::new();
        let mut ty = Ty::Struct(t);
        for part in path.split('.') {
            let (name, index) = match part.split_once('[') {
                Some((n, rest)) => {
                    let k: usize = rest
                        .strip_suffix(']')
                        .and_then(|k| k.parse().ok())
                        .ok_or_else(|| format!("`{path}`: bad index in `{part}`"))?;
                    (n, Some(k))
                }
                None => (part, None),
            };
            let Ty::Struct(ti) = ty else {
                return Err(format!("`{path}`: `{name}` is inside a non-message field"));
            };
            let (i, fty) = schema.field(ti, name).ok_or_else(|| {
                format!(
                    "`{path}`: {} has no field `{name}` (it has {})",
                    schema.types[ti].name,
                    schema.types[ti]
                        .fields
                        .iter()
                        .map(|f| f.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })?;
            steps.push(Step::Field(i));
            ty = fty.clone();
            if let Some(k) = index {
                let Ty::Array(e, _) = ty else {
                    return Err(format!("`{path}`: `{name}` is not an array"));
                };
                steps.push(Step::Index(k));
                ty = *e;
            }
        }
        Ok((Path(steps), ty))
    }

    /// The value at this path from `v` (`None` where a step does not apply).
    pub fn get<'a>(&self, d: &Decoded<'a>, v: Val<'a>) -> Option<Val<'a>> {
        let mut cur = v;
        for st in &self.0 {
            cur = match st {
                Step::Field(i) => d.field(cur, *i)?,
                Step::Index(k) => d.index(cur, *k)?,
            };
        }
        Some(cur)
    }

    /// The field indices of the path (array indices left out: a [`Need`] covers every
    /// element).
    fn fields(&self) -> impl Iterator<Item = usize> + '_ {
        self.0.iter().filter_map(|s| match s {
            Step::Field(i) => Some(*i),
            Step::Index(_) => None,
        })
    }
}

/// A vector or point (`x`, `y`) at a path.
#[derive(Debug, Clone)]
pub struct VecPath {
    x: Path,
    y: Path,
}

impl VecPath {
    fn resolve(schema: &Schema, t: usize, path: &str) -> Result<VecPath, String> {
        Ok(VecPath {
            x: Path::resolve(schema, t, &format!("{path}.x"))?.0,
            y: Path::resolve(schema, t, &format!("{path}.y"))?.0,
        })
    }
    fn get(&self, d: &Decoded, v: Val) -> Option<(f64, f64)> {
        Some((self.x.get(d, v)?.as_f64()?, self.y.get(d, v)?.as_f64()?))
    }
}

/// A quaternion's yaw at a path.
#[derive(Debug, Clone)]
pub struct QuatPath([Path; 4]);

impl QuatPath {
    fn resolve(schema: &Schema, t: usize, path: &str) -> Result<QuatPath, String> {
        let p = |c: &str| Path::resolve(schema, t, &format!("{path}.{c}")).map(|x| x.0);
        Ok(QuatPath([p("x")?, p("y")?, p("z")?, p("w")?]))
    }
    /// Yaw, rad; `None` for a zero (unset) quaternion.
    fn yaw(&self, d: &Decoded, v: Val) -> Option<f64> {
        let c = |i: usize| self.0[i].get(d, v).and_then(|x| x.as_f64());
        let (x, y, z, w) = (c(0)?, c(1)?, c(2)?, c(3)?);
        if x == 0.0 && y == 0.0 && z == 0.0 && w == 0.0 {
            return None;
        }
        Some((2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)))
    }
}

/// A time stamp (`sec`/`nanosec` in ROS 2, `secs`/`nsecs` in ROS 1) at a path.
#[derive(Debug, Clone)]
pub struct StampPath(Path, Path);

impl StampPath {
    fn resolve(schema: &Schema, t: usize, path: &str) -> Result<StampPath, String> {
        let r = |a: &str, b: &str| -> Result<StampPath, String> {
            Ok(StampPath(
                Path::resolve(schema, t, &format!("{path}.{a}"))?.0,
                Path::resolve(schema, t, &format!("{path}.{b}"))?.0,
            ))
        };
        r("sec", "nanosec").or_else(|e| r("secs", "nsecs").map_err(|_| e))
    }
    /// Nanoseconds; `None` when unset (zero).
    fn ns(&self, d: &Decoded, v: Val) -> Option<i64> {
        let s = self.0.get(d, v)?.as_i64()?;
        let n = self.1.get(d, v)?.as_i64()?;
        let t = s.checked_mul(1_000_000_000)?.checked_add(n)?;
        (t != 0).then_some(t)
    }
}

/// Ego pose at one instant (world frame of the odometry's header).
#[derive(Debug, Clone, PartialEq)]
pub struct EgoPose {
    pub stamp_ns: Option<i64>,
    pub frame: String,
    pub child_frame: String,
    pub x: f64,
    pub y: f64,
    /// rad, counter-clockwise from the frame's x axis.
    pub yaw: f64,
    /// m/s along the heading.
    pub v: f64,
    /// rad/s; 0 when the message has none.
    pub yaw_rate: f64,
}

/// One object as given (its frame is the list's).
#[derive(Debug, Clone, PartialEq)]
pub struct RawObject {
    /// `None`: the object has no track id (detections), so it cannot lead a pair.
    pub track: Option<i64>,
    pub class: Class,
    pub x: f64,
    pub y: f64,
    pub yaw: Option<f64>,
    /// (x, y) in the layout's velocity frame, m/s.
    pub vel: Option<(f64, f64)>,
    pub acc: Option<(f64, f64)>,
    pub length: f64,
}

/// An object list.
#[derive(Debug, Clone, PartialEq)]
pub struct RawObjects {
    pub stamp_ns: Option<i64>,
    pub frame: String,
    pub velocity_frame: VelocityFrame,
    pub objects: Vec<RawObject>,
}

/// What a compiled layout extracts from one message.
#[derive(Debug, Clone, PartialEq)]
pub enum Extracted {
    Ego(EgoPose),
    Accel(Option<i64>, f64),
    Objects(RawObjects),
}

/// A layout resolved against one channel's schema.
#[derive(Debug, Clone)]
pub enum Compiled {
    Ego(Box<CompiledEgo>),
    Accel { stamp: StampPath, accel: Path },
    Objects(Box<CompiledObjects>),
}

#[derive(Debug, Clone)]
pub struct CompiledEgo {
    stamp: StampPath,
    frame: Path,
    child: Option<Path>,
    pos: VecPath,
    quat: QuatPath,
    speed: Path,
    yaw_rate: Option<Path>,
}

#[derive(Debug, Clone)]
pub struct CompiledObjects {
    stamp: StampPath,
    frame: Path,
    list: Path,
    id: Path,
    class: Path,
    class_list: Option<(Path, Option<Path>)>,
    classes: Classes,
    pos: VecPath,
    quat: Option<QuatPath>,
    vel: Option<VecPath>,
    acc: Option<VecPath>,
    velocity_frame: VelocityFrame,
    length: Path,
}

fn elem_struct(schema: &Schema, t: usize, path: &str) -> Result<(Path, usize), String> {
    let (p, ty) = Path::resolve(schema, t, path)?;
    match ty {
        Ty::Array(e, _) => match *e {
            Ty::Struct(i) => Ok((p, i)),
            _ => Err(format!("`{path}` is not a list of messages")),
        },
        _ => Err(format!("`{path}` is not a list")),
    }
}

impl Compiled {
    pub fn new(layout: &Layout, schema: &Schema) -> Result<Compiled, String> {
        let r = schema.root;
        let p = |path: &str| Path::resolve(schema, r, path).map(|x| x.0);
        Ok(match layout {
            Layout::Ego(l) => Compiled::Ego(Box::new(CompiledEgo {
                stamp: StampPath::resolve(schema, r, &l.stamp)?,
                frame: p(&l.frame_id)?,
                child: l.child_frame_id.as_deref().map(p).transpose()?,
                pos: VecPath::resolve(schema, r, &l.position)?,
                quat: QuatPath::resolve(schema, r, &l.orientation)?,
                speed: p(&l.speed)?,
                yaw_rate: l.yaw_rate.as_deref().map(p).transpose()?,
            })),
            Layout::Accel(l) => Compiled::Accel {
                stamp: StampPath::resolve(schema, r, &l.stamp)?,
                accel: p(&l.accel)?,
            },
            Layout::Objects(l) => {
                let (list, e) = elem_struct(schema, r, &l.list)?;
                let q = |path: &str| Path::resolve(schema, e, path).map(|x| x.0);
                let (class, class_list) = match &l.class_list {
                    Some(cl) => {
                        let (lp, ce) = elem_struct(schema, e, cl)?;
                        let label = Path::resolve(schema, ce, &l.class)?.0;
                        let prob = l
                            .class_probability
                            .as_deref()
                            .map(|pp| Path::resolve(schema, ce, pp).map(|x| x.0))
                            .transpose()?;
                        (label, Some((lp, prob)))
                    }
                    None => (q(&l.class)?, None),
                };
                Compiled::Objects(Box::new(CompiledObjects {
                    stamp: StampPath::resolve(schema, r, &l.stamp)?,
                    frame: p(&l.frame_id)?,
                    list,
                    id: q(&l.id)?,
                    class,
                    class_list,
                    classes: l.classes.clone(),
                    pos: VecPath::resolve(schema, e, &l.position)?,
                    quat: l
                        .orientation
                        .as_deref()
                        .map(|o| QuatPath::resolve(schema, e, o))
                        .transpose()?,
                    vel: l
                        .velocity
                        .as_deref()
                        .map(|o| VecPath::resolve(schema, e, o))
                        .transpose()?,
                    acc: l
                        .acceleration
                        .as_deref()
                        .map(|o| VecPath::resolve(schema, e, o))
                        .transpose()?,
                    velocity_frame: l.velocity_frame,
                    length: q(&l.length)?,
                }))
            }
        })
    }

    /// The fields [`Compiled::extract`] reads, for the decoder to decode (and skip the rest).
    pub fn need(&self, schema: &Schema) -> Need {
        let r = schema.root;
        let mut need = Need::Fields(Vec::new());
        let mut add = |prefix: &[&Path], p: &Path| {
            let fields: Vec<usize> = prefix
                .iter()
                .flat_map(|q| q.fields())
                .chain(p.fields())
                .collect();
            need.add(schema, r, &fields);
        };
        match self {
            Compiled::Ego(c) => {
                let c = &**c;
                for p in [
                    &c.stamp.0, &c.stamp.1, &c.frame, &c.pos.x, &c.pos.y, &c.speed,
                ] {
                    add(&[], p);
                }
                for p in c.quat.0.iter().chain(&c.child).chain(&c.yaw_rate) {
                    add(&[], p);
                }
            }
            Compiled::Accel { stamp, accel } => {
                for p in [&stamp.0, &stamp.1, accel] {
                    add(&[], p);
                }
            }
            Compiled::Objects(c) => {
                let c = &**c;
                for p in [&c.stamp.0, &c.stamp.1, &c.frame] {
                    add(&[], p);
                }
                let l = &[&c.list][..];
                for p in [&c.id, &c.pos.x, &c.pos.y, &c.length] {
                    add(l, p);
                }
                let q = c.quat.iter().flat_map(|q| q.0.iter());
                let va = c.vel.iter().chain(&c.acc).flat_map(|v| [&v.x, &v.y]);
                for p in q.chain(va) {
                    add(l, p);
                }
                match &c.class_list {
                    None => add(l, &c.class),
                    Some((lp, prob)) => {
                        for p in std::iter::once(&c.class).chain(prob) {
                            add(&[&c.list, lp], p);
                        }
                    }
                }
            }
        }
        need
    }

    /// The quantities of one decoded message, or why it has none.
    pub fn extract(&self, d: &Decoded) -> Result<Extracted, String> {
        let v = d.root;
        let f = |p: &Path, what: &str| {
            p.get(d, v)
                .and_then(|x| x.as_f64())
                .ok_or_else(|| format!("no number at the {what} field"))
        };
        let text = |p: &Path| match p.get(d, v) {
            Some(Val::S(s)) => s.to_string(),
            _ => String::new(),
        };
        match self {
            Compiled::Ego(c) => {
                let CompiledEgo {
                    stamp,
                    frame,
                    child,
                    pos,
                    quat,
                    speed,
                    yaw_rate,
                } = &**c;
                let (x, y) = pos.get(d, v).ok_or("no ego position")?;
                Ok(Extracted::Ego(EgoPose {
                    stamp_ns: stamp.ns(d, v),
                    frame: text(frame),
                    child_frame: child.as_ref().map(text).unwrap_or_default(),
                    x,
                    y,
                    yaw: quat.yaw(d, v).unwrap_or(0.0),
                    v: f(speed, "speed")?,
                    yaw_rate: match yaw_rate {
                        Some(p) => f(p, "yaw rate")?,
                        None => 0.0,
                    },
                }))
            }
            Compiled::Accel { stamp, accel } => {
                Ok(Extracted::Accel(stamp.ns(d, v), f(accel, "acceleration")?))
            }
            Compiled::Objects(c) => c.extract(d).map(Extracted::Objects),
        }
    }
}

impl CompiledObjects {
    fn extract(&self, d: &Decoded) -> Result<RawObjects, String> {
        let v = d.root;
        let frame = match self.frame.get(d, v) {
            Some(Val::S(s)) => s.to_string(),
            _ => String::new(),
        };
        let list = self.list.get(d, v).map_or(&[][..], |l| d.elems(l));
        let mut objects = Vec::with_capacity(list.len());
        for &o in list {
            let Some((x, y)) = self.pos.get(d, o) else {
                return Err("an object without a position".into());
            };
            let label = match &self.class_list {
                None => self.class.get(d, o),
                Some((lp, prob)) => lp
                    .get(d, o)
                    .map_or(&[][..], |hs| d.elems(hs))
                    .iter()
                    .map(|&h| {
                        let p = prob
                            .as_ref()
                            .and_then(|p| p.get(d, h))
                            .and_then(|x| x.as_f64())
                            .unwrap_or(0.0);
                        (p, self.class.get(d, h))
                    })
                    .filter(|(p, _)| !p.is_nan())
                    // The most probable hypothesis; the first of equals.
                    .fold(
                        None,
                        |best: Option<(f64, Option<Val>)>, (p, l)| match best {
                            Some((bp, _)) if bp >= p => best,
                            _ => Some((p, l)),
                        },
                    )
                    .and_then(|(_, l)| l),
            };
            let class = label
                .as_ref()
                .map_or(Class::Unknown, |l| self.classes.class(l));
            objects.push(RawObject {
                track: self.id.get(d, o).and_then(|id| track_id(&id)),
                class,
                x,
                y,
                yaw: self.quat.as_ref().and_then(|q| q.yaw(d, o)),
                vel: self.vel.as_ref().and_then(|p| p.get(d, o)),
                acc: self.acc.as_ref().and_then(|p| p.get(d, o)),
                length: self
                    .length
                    .get(d, o)
                    .and_then(|x| x.as_f64())
                    .unwrap_or(f64::NAN),
            });
        }
        Ok(RawObjects {
            stamp_ns: self.stamp.ns(d, v),
            frame,
            velocity_frame: self.velocity_frame,
            objects,
        })
    }
}

/// A track id from an integer, a UUID (`uint8[16]`: the first 8 bytes little-endian when the
/// last 8 are zero, as `cf-scan convert` writes them, else a 62-bit FNV-1a hash) or a string
/// (its integer value, else its hash); `None` for an empty string or an all-zero UUID (no
/// track: plain detections).
pub fn track_id(v: &Val) -> Option<i64> {
    fn fnv(b: &[u8]) -> i64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for x in b {
            h ^= *x as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        (h & 0x3fff_ffff_ffff_ffff) as i64
    }
    if let Some(b) = v.bytes() {
        if b.is_empty() || b.iter().all(|x| *x == 0) {
            return None;
        }
        if b.len() == 16 && b[8..].iter().all(|x| *x == 0) {
            let lo = u64::from_le_bytes(b[..8].try_into().expect("8 bytes"));
            if let Ok(x) = i64::try_from(lo) {
                return Some(x);
            }
        }
        return Some(fnv(b));
    }
    match v {
        Val::S(s) if s.trim().is_empty() => None,
        Val::S(s) => Some(s.trim().parse().unwrap_or_else(|_| fnv(s.as_bytes()))),
        other => other.as_i64(),
    }
}
