//! Library errors are typed (a caller can match them) and name no command-line flag; the CLI
//! names the flag.

mod common;

use cf_scan::Error;
use cf_scan::control::ControlError;
use cf_scan::control::calibrate::{NutsOptions, Prior, Row, calibrate};
use cf_scan::model::{FitOptions, ModelError, fit};

#[test]
fn errors_are_typed_and_name_no_flag() {
    // Two windows of dimension 3 are too few for two components.
    let data = [0.0, 1.0, 2.0, 1.0, 0.5, 0.0];
    let opts = FitOptions {
        components: 2,
        ..FitOptions::default()
    };
    let e = fit(&data, 3, &opts).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Model(ModelError::TooFewWindows {
                windows: 2,
                components: 2,
                dim: 3,
                needed: 8
            })
        ),
        "{e:?}"
    );
    let e = fit(
        &data,
        3,
        &FitOptions {
            components: 0,
            ..opts
        },
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            Error::Setting {
                setting: "components",
                ..
            }
        ),
        "{e:?}"
    );
    assert!(!e.to_string().contains("--"), "{e}");

    let e = calibrate(&[], &Prior::default(), &NutsOptions::default()).unwrap_err();
    assert!(matches!(e, Error::Control(ControlError::NoRows)), "{e:?}");
    let bad = Row {
        v: f64::NAN,
        dv: 0.0,
        gap: 10.0,
        v_next: 1.0,
    };
    let e = calibrate(&[bad], &Prior::default(), &NutsOptions::default()).unwrap_err();
    assert!(
        matches!(e, Error::Control(ControlError::NonFiniteRows)),
        "{e:?}"
    );
}

#[test]
fn the_cli_names_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let data = common::synth_dir(tmp.path(), 0.5, 3);
    let out = tmp.path().join("out");
    let o = common::cf_scan(&[
        "scan",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--fractions",
        "60",
        "--quiet",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--fractions: "), "{err}");
    let o = common::cf_scan(&["synth", "--out", out.to_str().unwrap(), "--lanes", "7"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--lanes: must be 2, 3 or 4"),
        "{err}"
    );
}
