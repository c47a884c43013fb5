//! Flag groups shared by several subcommands, each defined and documented once here.

use std::path::PathBuf;

use cf_scan::control::calibrate::{NutsOptions, Prior};
use cf_scan::features::WindowSpec;
use cf_scan::ingest::IngestOptions;
use cf_scan::ingest::pair_table::{ColumnMap, LengthUnit, PositionRef};
use cf_scan::intensity::JsMethod;
use cf_scan::model::{FitOptions, parse_components};
use cf_scan::pairs::{ExtractOptions, Rules};
use cf_scan::{Error, Result};

/// `--seed`, the one seed of a command (every random choice it makes derives from it).
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct SeedArg {
    /// Random seed; the same seed gives the same outputs.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Fleet-log (MCAP) topics that make a file a car-following log.
#[derive(Debug, Clone, clap::Args)]
pub struct TopicArgs {
    /// Fleet logs (MCAP): topic of the ego state [default: /ego/state; ROS logs: found by
    /// message type, e.g. nav_msgs/msg/Odometry].
    #[arg(long)]
    pub ego_topic: Option<String>,
    /// Fleet logs (MCAP): topic of the tracked objects [default: /perception/objects; ROS
    /// logs: found by message type, e.g. autoware_perception_msgs/msg/TrackedObjects].
    #[arg(long)]
    pub objects_topic: Option<String>,
    /// ROS logs: topic of the ego acceleration (sensor_msgs/msg/Imu, geometry_msgs/msg/Accel*)
    /// [default: found by message type; none: differentiated from the speed].
    #[arg(long)]
    pub accel_topic: Option<String>,
}

impl TopicArgs {
    /// Fleet options with these topics.
    pub fn fleet(&self) -> cf_scan::ingest::fleet::FleetOptions {
        cf_scan::ingest::fleet::FleetOptions {
            ego_topic: self.ego_topic.clone(),
            objects_topic: self.objects_topic.clone(),
            accel_topic: self.accel_topic.clone(),
            ..Default::default()
        }
    }
}

/// ROS fleet logs: how the leader is found from geometry, and the ego's dimensions.
#[derive(Debug, Clone, clap::Args)]
pub struct GeometryArgs {
    /// ROS logs: width of the lane corridor around the ego's path, m (leaders are within half
    /// of it).
    #[arg(long, default_value_t = 3.5)]
    pub lane_width: f64,
    /// ROS logs: object classes that can be leaders (vehicle, cyclist, pedestrian, unknown).
    #[arg(long, value_delimiter = ',', default_value = "vehicle")]
    pub leader_classes: Vec<String>,
    /// ROS logs without `vehicle_info` metadata: the ego's Autoware vehicle_info.param.yaml.
    #[arg(long)]
    pub vehicle_info: Option<PathBuf>,
    /// ROS logs without `vehicle_info` metadata: the ego's length, m (with --ego-front).
    #[arg(long, requires = "ego_front", conflicts_with = "vehicle_info")]
    pub ego_length: Option<f64>,
    /// ROS logs without `vehicle_info` metadata: base_link (rear axle) to front bumper, m.
    #[arg(long, requires = "ego_length")]
    pub ego_front: Option<f64>,
}

impl GeometryArgs {
    /// Sets the corridor and vehicle of `f`.
    pub fn apply(&self, f: &mut cf_scan::ingest::fleet::FleetOptions) -> Result<()> {
        use cf_scan::ingest::fleet::{ros::layout::Class, vehicle::VehicleInfo};
        if !(self.lane_width.is_finite() && self.lane_width > 0.0 && self.lane_width < 20.0) {
            return Err(Error::Usage("--lane-width must be in (0, 20) m".into()));
        }
        f.corridor.lane_width = self.lane_width;
        f.corridor.classes = self
            .leader_classes
            .iter()
            .map(|c| {
                Class::parse(c.trim()).ok_or_else(|| {
                    Error::Usage(format!(
                        "--leader-classes: `{c}` is not vehicle, cyclist, pedestrian or unknown"
                    ))
                })
            })
            .collect::<Result<_>>()?;
        f.vehicle = match (&self.vehicle_info, self.ego_length, self.ego_front) {
            (Some(p), _, _) => Some(VehicleInfo::from_file(p)?),
            (None, Some(l), Some(fr)) => Some(
                VehicleInfo::from_flags(l, fr)
                    .map_err(|e| Error::Usage(format!("--ego-length/--ego-front: {e}")))?,
            ),
            _ => None,
        };
        Ok(())
    }
}

/// NUTS settings of the Bayesian IDM calibration (`calibrate`, `study`).
#[derive(Debug, Clone, clap::Args)]
pub struct NutsArgs {
    /// NUTS chains per calibration.
    #[arg(long, default_value_t = 4)]
    pub chains: usize,
    /// NUTS tuning (warm-up) iterations per chain.
    #[arg(long, default_value_t = 1000)]
    pub tune: u64,
    /// NUTS kept draws per chain.
    #[arg(long, default_value_t = 1000)]
    pub draws: u64,
    /// NUTS target acceptance [default: 0.9 for `calibrate`; 0.99 for `study`, whose per-pair
    /// posteriors from a few rows (3 % of a 50 s pair is 8) have funnel-shaped tails in σ where
    /// 0.9 diverges on most pairs; 0.99 removes nearly all divergences at about twice the cost].
    #[arg(long)]
    pub target_accept: Option<f64>,
    /// Prior sd of log θ (all five IDM parameters); the prior medians are the study's.
    #[arg(long, default_value_t = 1.0)]
    pub prior_sd: f64,
}

impl NutsArgs {
    /// The prior and sampler settings; `target_accept` is the command's default, `dt` the
    /// time step between a row and its next speed, s.
    pub fn options(&self, target_accept: f64, seed: u64, dt: f64) -> Result<(Prior, NutsOptions)> {
        let target_accept = self.target_accept.unwrap_or(target_accept);
        if !(self.prior_sd > 0.0 && target_accept > 0.0 && target_accept < 1.0) {
            return Err(Error::Usage(
                "--prior-sd must be positive, --target-accept in (0, 1)".into(),
            ));
        }
        let prior = Prior {
            log_theta_sd: [self.prior_sd; 5],
            ..Prior::default()
        };
        let nuts = NutsOptions {
            chains: self.chains.max(1),
            tune: self.tune,
            draws: self.draws.max(4),
            seed,
            target_accept,
            dt,
        };
        Ok((prior, nuts))
    }
}

/// Ingest options shared by every command that reads trajectory inputs.
#[derive(Debug, Clone, clap::Args)]
pub struct IngestArgs {
    /// Pair-extraction rules for highD.
    #[arg(long, value_enum, default_value_t = RulesArg::Corrected)]
    rules: RulesArg,
    /// Shortest pair kept, s (the study used 50).
    #[arg(long, default_value_t = 20.0)]
    min_duration: f64,
    /// Follower vehicle classes to keep, comma-separated (highD: car, truck); default all.
    #[arg(long, value_delimiter = ',')]
    classes: Vec<String>,
    /// Output sample rate, Hz.
    #[arg(long, default_value_t = 5.0)]
    rate: f64,
    /// Length unit of pair tables (positions, lengths, speeds, accelerations).
    #[arg(long, value_enum)]
    length_unit: Option<UnitArg>,
    /// Column mapping for pair tables of other layouts: FIELD=COLUMN, repeatable
    /// (fields in schemas/pair-table-mapping.md).
    #[arg(long = "map", value_name = "FIELD=COLUMN")]
    map: Vec<String>,
    /// Column mapping file (JSON, schemas/pair-table-mapping.md); --map entries override it.
    #[arg(long)]
    mapping: Option<PathBuf>,
    /// Rate of a mapped `frame` column when the table has no time column, Hz.
    #[arg(long)]
    frame_rate_hz: Option<f64>,
    /// Where mapped positions sit on the vehicles.
    #[arg(long, value_enum)]
    position_ref: Option<PosArg>,
    #[command(flatten)]
    topics: TopicArgs,
    #[command(flatten)]
    geometry: GeometryArgs,
    /// Fleet logs (MCAP): a chunk with a bad CRC is an error instead of skipped with a warning.
    #[arg(long)]
    strict: bool,
    /// Fleet logs (MCAP): longest hole in time inside a pair, s.
    #[arg(long, default_value_t = 0.5)]
    max_hole: f64,
    /// Fleet logs (MCAP): how far out of time order messages may come, s of log time.
    #[arg(long, default_value_t = 60.0)]
    reorder_window: f64,
    /// Fleet logs (MCAP): field names of logs with other schemas (JSON, schemas/fleet.md).
    #[arg(long)]
    fleet_mapping: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum RulesArg {
    Corrected,
    Historical,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum UnitArg {
    M,
    Ft,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PosArg {
    Front,
    Rear,
}

impl IngestArgs {
    pub fn options(&self) -> Result<IngestOptions> {
        let extract = ExtractOptions {
            rules: match self.rules {
                RulesArg::Corrected => Rules::Corrected,
                RulesArg::Historical => Rules::Historical,
            },
            min_duration_s: self.min_duration,
            classes: self
                .classes
                .iter()
                .map(|c| c.trim().to_ascii_lowercase())
                .filter(|c| !c.is_empty())
                .collect(),
            rate_hz: self.rate,
        };
        if extract.min_duration_s.is_nan() || extract.min_duration_s < 0.0 {
            return Err(Error::Usage("--min-duration must be >= 0".into()));
        }
        if !(extract.rate_hz.is_finite() && extract.rate_hz > 0.0) {
            return Err(Error::Usage("--rate must be positive".into()));
        }
        let mut map = match &self.mapping {
            Some(p) => Some(ColumnMap::from_file(p)?),
            None => None,
        };
        if !self.map.is_empty() || self.frame_rate_hz.is_some() || self.position_ref.is_some() {
            let m = map.get_or_insert_with(ColumnMap::default);
            for kv in &self.map {
                let (k, v) = kv.split_once('=').ok_or_else(|| {
                    Error::Usage(format!("--map expects FIELD=COLUMN, got `{kv}`"))
                })?;
                m.columns.insert(k.trim().to_string(), v.trim().to_string());
            }
            if let Some(fr) = self.frame_rate_hz {
                m.frame_rate_hz = Some(fr);
            }
            if let Some(p) = self.position_ref {
                m.position_ref = match p {
                    PosArg::Front => PositionRef::Front,
                    PosArg::Rear => PositionRef::Rear,
                };
            }
            m.validate()?;
        }
        if !(self.reorder_window.is_finite() && self.reorder_window >= 0.0) {
            return Err(Error::Usage("--reorder-window must be >= 0".into()));
        }
        if !(self.max_hole.is_finite() && self.max_hole > 0.0) {
            return Err(Error::Usage("--max-hole must be positive".into()));
        }
        let mut fleet = cf_scan::ingest::fleet::FleetOptions {
            strict: self.strict,
            max_hole_s: self.max_hole,
            reorder_window_s: self.reorder_window,
            fields: match &self.fleet_mapping {
                Some(p) => cf_scan::ingest::fleet::FieldMap::from_file(p)?,
                None => Default::default(),
            },
            ..self.topics.fleet()
        };
        self.geometry.apply(&mut fleet)?;
        Ok(IngestOptions {
            fleet,
            extract,
            map,
            length_unit: self.length_unit.map(|u| match u {
                UnitArg::M => LengthUnit::M,
                UnitArg::Ft => LengthUnit::Ft,
            }),
        })
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum JsArg {
    /// Tensor Gauss–Hermite quadrature (deterministic).
    Quad,
    /// Monte Carlo as in the study (seeded).
    Mc,
}

/// Options of the Jensen–Shannon estimator (`score`, `scan`, `study`, `simulate`).
#[derive(Debug, Clone, clap::Args)]
pub struct JsArgs {
    /// JS estimator.
    #[arg(long, value_enum, default_value_t = JsArg::Quad)]
    js: JsArg,
    /// Quadrature nodes per dimension per component (refined per frame unless --no-refine).
    #[arg(long, default_value_t = 4)]
    js_nodes: usize,
    /// Quadrature without the per-frame accuracy check and refinement.
    #[arg(long)]
    no_refine: bool,
    /// Monte Carlo draws per distribution per frame.
    #[arg(long, default_value_t = 256)]
    js_samples: usize,
}

impl JsArgs {
    /// The estimator; `seed` seeds Monte Carlo.
    pub fn method(&self, seed: u64) -> JsMethod {
        match self.js {
            JsArg::Quad => JsMethod::Quadrature {
                nodes: self.js_nodes.max(1),
                adaptive: !self.no_refine,
            },
            JsArg::Mc => JsMethod::MonteCarlo {
                samples: self.js_samples.max(1),
                seed,
            },
        }
    }
}

/// Model-fitting options shared by `fit` and `scan`.
#[derive(Debug, Clone, clap::Args)]
pub struct FitArgs {
    /// Mixture components K, or `auto` to choose K by BIC over --k-range.
    #[arg(long, default_value = "6")]
    pub components: String,
    /// Range of K tried by `--components auto`.
    #[arg(long, default_value = "2..=10")]
    pub k_range: String,
    /// Randomly chosen training pairs (seeded); 0 = all.
    #[arg(long, default_value_t = 200)]
    pub train_pairs: usize,
    /// `--seed`: of the training-pair choice, of k-means++ and (in `scan` and `study`) of
    /// everything else the command draws.
    #[command(flatten)]
    pub seed: SeedArg,
    /// k-means++ + EM restarts; the best log-likelihood is kept.
    #[arg(long, default_value_t = 3)]
    pub n_init: usize,
    #[arg(long, default_value_t = 300)]
    pub max_iter: usize,
    /// Convergence tolerance on the mean log-likelihood per window, nats.
    #[arg(long, default_value_t = 1e-4)]
    pub tol: f64,
    /// Covariance floor added to the diagonal, physical units (scikit-learn's reg_covar).
    #[arg(long, default_value_t = 1e-6)]
    pub reg_covar: f64,
    /// History samples (t−h+1..t).
    #[arg(long, default_value_t = 5)]
    pub history: usize,
    /// Future samples (t+1..t+f) of follower acceleration.
    #[arg(long, default_value_t = 3)]
    pub future: usize,
}

impl FitArgs {
    /// The window layout, EM options and the K values to try.
    pub fn options(&self) -> Result<(WindowSpec, FitOptions, Vec<usize>)> {
        let spec = WindowSpec {
            history: self.history,
            future: self.future,
        };
        if spec.history == 0 || spec.future == 0 {
            return Err(Error::Usage(
                "--history and --future must be at least 1".into(),
            ));
        }
        let base = FitOptions {
            components: 1,
            n_init: self.n_init.max(1),
            max_iter: self.max_iter,
            tol: self.tol,
            reg_covar: self.reg_covar,
            seed: self.seed.seed,
        };
        Ok((
            spec,
            base,
            parse_components(&self.components, &self.k_range)?,
        ))
    }
}
