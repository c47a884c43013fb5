//! The cases the default JS estimator is known to need (`docs/js-estimator.md`), each as a
//! frame where the plain tensor rule is off by more than the accuracy bound and the default
//! is not.

use crate::intensity::testing::{REFERENCE_MC, js_3d};
use crate::intensity::{JsMethod, audit};

#[test]
fn a_narrow_component_inside_a_broad_one() {
    // f one narrow component; g the same narrow one (slightly moved) and a broad one, as on
    // models of generated traffic: the broad source's own nodes miss the shell that the
    // narrow components put into H (the plain rule is off by more than the bound); the
    // broad source is unresolved (the narrow ones' sd is 0.15 of its own) and randomised.
    let diag = |s: f64| vec![s * s, 0.0, 0.0, 0.0, s * s, 0.0, 0.0, 0.0, s * s];
    let cf = vec![diag(0.06), diag(0.4)];
    let cg = vec![diag(0.065), diag(0.4)];
    let (wf, wg) = ([1.0, 0.0], [0.72, 0.28]);
    let mf = [0.0, 0.0, 0.0, 0.5, 0.5, 0.5];
    let mg = [0.02, 0.01, 0.0, 0.05, 0.0, -0.05];
    let mut js = js_3d(&cf, &cg, &wf, &mf, &wg, &mg);
    let reference = js(REFERENCE_MC);
    let default = js(JsMethod::default());
    let own_nodes = js(JsMethod::Quadrature {
        nodes: 4,
        adaptive: false,
    });
    let bound = audit::js_bound(reference);
    eprintln!("reference {reference:.5}, default {default:.5}, own nodes {own_nodes:.5}");
    assert!(
        (default - reference).abs() < bound,
        "{default} vs {reference}"
    );
    assert!(
        (own_nodes - reference).abs() > bound,
        "{own_nodes} vs {reference}"
    );
}

#[test]
fn crossing_slabs() {
    // Two slabs at different orientations (sd 0.09, 0.34, 0.8 along the axes; sd 0.08,
    // 0.16, 0.9 rotated by Euler xyz 60°, 30°, 45°), as the broad components of the K = 6
    // model of generated traffic, in both mixtures with other weights and means; neither
    // is narrow. The tensor rules agree with themselves on a wrong value, the Sobol points
    // do not (the figures: `docs/js-estimator.md`); each slab is unresolved in the other's
    // frame (sd 0.17–0.35 of its own).
    let a = vec![0.0081, 0.0, 0.0, 0.0, 0.1156, 0.0, 0.0, 0.0, 0.64];
    let b = vec![
        0.506_890_081_682_128_3,
        -0.276_837_5,
        0.273_917_352_388_675_2,
        -0.276_837_5,
        0.167_234_918_317_871_46,
        -0.142_073_566_983_370_6,
        0.273_917_352_388_675_2,
        -0.142_073_566_983_370_6,
        0.167_875,
    ];
    let (cf, cg) = (vec![a.clone(), b.clone()], vec![a, b]);
    let (wf, wg) = ([0.6, 0.4], [0.3, 0.7]);
    let mf = [0.0, 0.0, 0.0, 0.1, 0.0, 0.0];
    let mg = [0.05, 0.1, 0.0, 0.0, 0.05, 0.1];
    let mut js = js_3d(&cf, &cg, &wf, &mf, &wg, &mg);
    let reference = js(REFERENCE_MC);
    let default = js(JsMethod::default());
    let bound = audit::js_bound(reference);
    assert!(
        (reference - 0.12716).abs() < 1.5e-3,
        "reference {reference}"
    );
    for nodes in [6, 16] {
        let tensor = js(JsMethod::Quadrature {
            nodes,
            adaptive: false,
        });
        eprintln!("{nodes} nodes: {tensor:.5}");
        assert!(
            (tensor - reference).abs() > bound,
            "{tensor} vs {reference}"
        );
    }
    // The audit's second rule (`audit::AUDIT_QMC_POINTS`) sees the crossing too.
    let qmc = js(JsMethod::QuasiMonteCarlo {
        points: audit::AUDIT_QMC_POINTS,
        seed: 11,
    });
    assert!(
        (qmc - reference).abs() < 0.25 * bound,
        "{qmc} vs {reference}"
    );
    eprintln!("reference {reference:.5}, default {default:.5}, quasi-MC {qmc:.5}");
    assert!(
        (default - reference).abs() < 0.25 * bound,
        "{default} vs {reference}"
    );
}

#[test]
fn slab_with_narrow_components_on_a_fitted_model() {
    // A frame of the model fitted to a generated recording (`synth --seed 4 --minutes 3`,
    // `fit`) scored on the authors' highD pairs, where the estimator of 2026-12-18
    // (narrow and slab paths) gave 0.0695 against 0.0548 (7.3x the bound): g's component
    // 5 (weight 0.16, sd 0.048, 0.14, 0.43) holds f's components 0 and 1 (weight 0.34 and
    // 0.66, sd 0.03–0.11), thin in its frame; everything else is at least 300 times
    // lighter. The plain rule, 4 and 16 nodes, misses by 0.015 and 0.003 nats.
    let split = |v: &[f64]| -> Vec<Vec<f64>> { v.chunks(9).map(|c| c.to_vec()).collect() };
    let (cf, cg) = (split(&COV_F), split(&COV_G));
    let mut js = js_3d(&cf, &cg, &W_F, &M_F, &W_G, &M_G);
    let reference = js(REFERENCE_MC);
    let bound = audit::js_bound(reference);
    assert!(
        (reference - 0.05476).abs() < 1.5e-3,
        "reference {reference}"
    );
    for nodes in [4, 16] {
        let tensor = js(JsMethod::Quadrature {
            nodes,
            adaptive: false,
        });
        eprintln!("{nodes} nodes: {tensor:.5}");
        assert!(
            (tensor - reference).abs() > bound,
            "{tensor} vs {reference}"
        );
    }
    let default = js(JsMethod::default());
    eprintln!("reference {reference:.5}, default {default:.5}");
    assert!(
        (default - reference).abs() < 0.5 * bound,
        "{default} vs {reference}"
    );
}

// The frame of `slab_with_narrow_components_on_a_fitted_model`: the model's conditional
// covariances (row-major 3×3, f's six then g's six, (m/s²)²) and the frame's weights and means
// (m/s²), printed with `{:?}`.
const COV_F: [f64; 54] = [
    0.002871636392093313,
    0.0024825219042666075,
    0.0025552687932635237,
    0.0024825219042666075,
    0.005076028642650665,
    0.004785825171074454,
    0.0025552687932635237,
    0.004785825171074454,
    0.007442514049396803,
    0.0031676035211452014,
    0.002049185666859188,
    0.0023865087340759206,
    0.002049185666859188,
    0.004632168577210161,
    0.0037261804630531192,
    0.0023865087340759206,
    0.0037261804630531192,
    0.006578436706644264,
    1.486861122210934,
    1.335974068258437,
    1.1737803469126065,
    1.335974068258437,
    2.6784766975097245,
    2.415858465843694,
    1.1737803469126065,
    2.415858465843694,
    3.6274890734277845,
    0.12005749715371472,
    0.08760611556519513,
    0.08354234987861145,
    0.08760611556519513,
    0.1769034025705315,
    0.16697035150246897,
    0.08354234987861145,
    0.16697035150246897,
    0.16442195217164035,
    0.0024789684170029858,
    0.001290569011164585,
    0.0012154036286060425,
    0.001290569011164585,
    0.0033387898330921664,
    0.0021284047288366234,
    0.0012154036286060425,
    0.0021284047288366234,
    0.004202311658072645,
    0.005980737831359495,
    0.00712906983638939,
    0.006700499179939395,
    0.00712906983638939,
    0.015778049729667842,
    0.015242355143535308,
    0.006700499179939395,
    0.015242355143535308,
    0.15454589965724164,
];
const COV_G: [f64; 54] = [
    0.0029101033202868776,
    0.0025508047978630155,
    0.0026494017279892618,
    0.0025508047978630155,
    0.005202551537982769,
    0.004962294531625999,
    0.0026494017279892618,
    0.004962294531625999,
    0.007695259449578051,
    0.003796545640766147,
    0.0031917833693456688,
    0.004112528127776016,
    0.0031917833693456688,
    0.006740476706782239,
    0.006925361957573484,
    0.004112528127776016,
    0.006925361957573484,
    0.011463074858068079,
    1.6428417991545672,
    1.5677823514265588,
    1.3852575366493671,
    1.5677823514265588,
    3.1131634845002125,
    2.869799307423964,
    1.3852575366493671,
    2.869799307423964,
    4.20384131113934,
    0.14406056493271974,
    0.13487834293213816,
    0.13367700873957886,
    0.13487834293213816,
    0.2727811936182045,
    0.268204168496443,
    0.13367700873957886,
    0.268204168496443,
    0.2718856184182067,
    0.002827963981139825,
    0.001853792370562806,
    0.001961597125532309,
    0.001853792370562806,
    0.004261783487415481,
    0.0033674876901349515,
    0.001961597125532309,
    0.0033674876901349515,
    0.005894578268427694,
    0.006847488084806674,
    0.00902387117390227,
    0.010701432489136922,
    0.00902387117390227,
    0.02021472842591987,
    0.024572023680269034,
    0.010701432489136922,
    0.024572023680269034,
    0.18372459727620355,
];
const W_F: [f64; 6] = [
    0.3425360605591231,
    0.6559967035592603,
    0.00011604914246225949,
    5.871763157469414e-07,
    4.805448816793701e-20,
    0.0013505995628387082,
];
const M_F: [f64; 18] = [
    -0.5703524216830588,
    -0.568112395966028,
    -0.5668469090737825,
    -0.5782909380041714,
    -0.5702168014109217,
    -0.5575251447562288,
    -1.647107943483115,
    -2.350113289947438,
    -2.438640278988883,
    -0.4212385196560342,
    -0.5395562576647088,
    -0.5095076737949822,
    -0.5187325054161174,
    -0.4708498049974531,
    -0.4330169153848738,
    -0.4835280647053316,
    -0.4350640046223021,
    -0.5336223018448862,
];
const W_G: [f64; 6] = [
    0.3753374167795372,
    0.462536612291452,
    2.6031229334247744e-11,
    1.2040379942417233e-06,
    1.0485235390091774e-05,
    0.16211428162959526,
];
const M_G: [f64; 18] = [
    -0.5623996023675945,
    -0.5674320386345162,
    -0.571696739159182,
    -0.5655346975771189,
    -0.5571256723274989,
    -0.5477337929619275,
    -0.9839181595829163,
    -1.4308906507381915,
    -1.7945716550908597,
    -0.49796273072116715,
    -0.4437444150971495,
    -0.4247877684497702,
    -0.5518641125854433,
    -0.5369450345687731,
    -0.5164184971064072,
    -0.539253165406407,
    -0.5231865201503076,
    -0.4748240022843163,
];
