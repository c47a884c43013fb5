//! The study's own files besides the simulation's: `split.csv` and the parameter table.

use std::io::Write as _;
use std::path::Path;

use crate::control::policy::Policy;
use crate::control::simulate::PairSimulation;
use crate::io::AtomicFile;
use crate::pairs::Pair;
use crate::{Error, Result};

use super::POLICY_KINDS;
use super::split::{Role, Split};

/// Writes `split.csv`: every pair's role, in split order.
pub fn write_split(dir: &Path, pairs: &[Pair], sp: &Split) -> Result<()> {
    let (order, role) = (&sp.order, &sp.role);
    let split_path = dir.join("split.csv");
    let (file, mut h) = AtomicFile::create(&split_path)?;
    let mut txt = String::from("pair_id,role,samples,duration_s\n");
    for &i in order.iter() {
        let r = match role[i] {
            Role::Train => "train",
            Role::Test => "test",
            Role::Unused => "unused",
        };
        let p = &pairs[i];
        txt.push_str(&format!(
            "{},{r},{},{:.1}\n",
            crate::io::csv_field(&p.pair_id),
            p.samples.len(),
            p.samples.duration_s()
        ));
    }
    h.write_all(txt.as_bytes())
        .map_err(|e| Error::io(&split_path, e))?;
    drop(h);
    file.commit()?;
    Ok(())
}

/// Posterior medians of the three policies of every test pair (Markdown).
pub fn parameter_table(sims: &[PairSimulation], policies: &[[Policy; 3]]) -> String {
    let mut s = String::from(
        "## Posterior medians of the calibrated policies\n\n| pair | policy | v0 [m/s] | s0 [m] | T [s] | a_max [m/s²] | b [m/s²] | s_e(15 m/s) [m] |\n|---|---|---|---|---|---|---|---|\n",
    );
    for (i, (sim, pol)) in sims.iter().zip(policies).enumerate() {
        for (p, (_, short)) in pol.iter().zip(POLICY_KINDS) {
            let m = p.medians();
            let idm = crate::control::idm::Idm::new(m);
            let se = if 15.0 < idm.v0 {
                format!("{:.1}", idm.equilibrium_gap(15.0))
            } else {
                "—".into()
            };
            s.push_str(&format!(
                "| P{} `{}` | π_{short} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {se} |\n",
                i + 1,
                sim.pair_id,
                m[0],
                m[1],
                m[2],
                m[3],
                m[4]
            ));
        }
    }
    s.push('\n');
    s
}
