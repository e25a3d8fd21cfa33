//! The model-residual bound (ARCHITECTURE §4.8): a robust controller whose
//! artifact carries δ_k decides exactly what the same controller without it
//! decides for floors raised by δ_k; CEMPC ignores it; the loader refuses a
//! bound that does not fit the artifact.

use ddrmpc_online::encoding::fixture::{example_artifact, example_model_residual};
use ddrmpc_online::encoding::{decode, encode, validate, ArtifactError};
use ddrmpc_online::mode::Mode;
use ddrmpc_online::step::{Controller, ControllerOptions, StepInput, StepOutput};

const H: usize = 6;
const T0: i64 = 1_515_024_000; // 2018-01-04T00:00:00Z, a winter night

fn step(c: &mut Controller, air_c: f64, floors_c: &[f64]) -> StepOutput {
    let x0 = [air_c, air_c - 4.0, air_c - 4.0, air_c - 1.0];
    let amb = [-3.0, -3.5, -4.0, -4.0, -4.5, -5.0];
    let sol = [0.0; H];
    c.step(&StepInput {
        time_utc: T0,
        x0_c: &x0,
        forecast_ambient_c: &amb,
        forecast_solar_w_m2: &sol,
        floors_c,
    })
}

#[test]
fn a_robust_plan_with_the_bound_is_the_plan_for_the_raised_floors() {
    let plain = example_artifact(H);
    let mut with = plain.clone();
    let residual = example_model_residual(H);
    let raise = residual.floor_raise_k.clone();
    assert!(raise.iter().all(|&d| d > 0.05), "{raise:?}");
    with.model_residual = Some(residual);
    validate(with.clone()).unwrap();
    let floors = [18.0; H];
    let raised: Vec<f64> = floors.iter().zip(&raise).map(|(f, d)| f + d).collect();
    let options = ControllerOptions::default();
    for mode in [
        Mode::Ddrmpc,
        Mode::DdrmpcLead,
        Mode::DdrmpcLeadCs,
        Mode::Rmpc { omega: 2.0 },
    ] {
        let mut a = Controller::new(&validate(with.clone()).unwrap(), mode, options).unwrap();
        let mut b = Controller::new(&validate(plain.clone()).unwrap(), mode, options).unwrap();
        assert_eq!(a.floor_raise_k(), &raise[..]);
        assert!(b.floor_raise_k().is_empty());
        for air in [17.0, 18.5, 21.0] {
            let x = step(&mut a, air, &floors);
            let y = step(&mut b, air, &raised);
            assert_eq!(x.status, y.status, "{mode:?} at {air}");
            assert_eq!(x.heating_w, y.heating_w, "{mode:?} at {air}");
            assert_eq!(x.predicted_air_c, y.predicted_air_c, "{mode:?} at {air}");
            // And the raise costs heat: the plan for the request's floors heats less.
            let z = step(&mut b, air, &floors);
            assert!(
                z.heating_w <= x.heating_w + 1e-6,
                "{mode:?} at {air}: {} > {}",
                z.heating_w,
                x.heating_w
            );
        }
    }
    // CEMPC plans on the model alone: the bound is not applied.
    let mut a = Controller::new(&validate(with.clone()).unwrap(), Mode::Cempc, options).unwrap();
    let mut b = Controller::new(&validate(plain.clone()).unwrap(), Mode::Cempc, options).unwrap();
    assert!(a.floor_raise_k().is_empty());
    assert_eq!(
        step(&mut a, 18.5, &floors).heating_w,
        step(&mut b, 18.5, &floors).heating_w
    );
}

#[test]
fn the_bound_round_trips_and_a_bad_one_is_refused_by_field() {
    let mut a = example_artifact(H);
    a.model_residual = Some(example_model_residual(H));
    assert_eq!(decode(&encode(&a)).unwrap(), a);
    let refused = |f: &dyn Fn(&mut ddrmpc_online::artifact::ModelResidual)| -> String {
        let mut b = a.clone();
        f(b.model_residual.as_mut().unwrap());
        match validate(b) {
            Err(e @ (ArtifactError::Inconsistent(_) | ArtifactError::NonFinite { .. })) => e.to_string(),
            other => panic!("accepted or wrong error: {other:?}"),
        }
    };
    let e = refused(&|r| {
        r.floor_raise_k.pop();
    });
    assert!(
        e.contains("model_residual.floor_raise_k has 5 entries, expected the horizon 6"),
        "{e}"
    );
    let e = refused(&|r| r.floor_raise_k[2] = -0.1);
    assert!(e.contains("model_residual.floor_raise_k[2] is negative"), "{e}");
    let e = refused(&|r| r.floor_raise_k[1] = f64::NAN);
    assert!(e.contains("model_residual.floor_raise_k"), "{e}");
    let e = refused(&|r| r.scale_k[0] = 0.0);
    assert!(e.contains("model_residual.scale_k[0] is not positive"), "{e}");
    let e = refused(&|r| r.theta += 0.01);
    assert!(e.contains("model_residual.theta"), "{e}");
    let e = refused(&|r| r.order_statistic_k = 46);
    assert!(
        e.contains("model_residual.order_statistic_k = 46 is outside [1, 45]"),
        "{e}"
    );
    let e = refused(&|r| r.epsilon = 1.5);
    assert!(e.contains("model_residual.epsilon"), "{e}");
}
