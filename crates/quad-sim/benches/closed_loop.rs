//! Benchmarks: one closed-loop step (RK4 model + motors + drag + wind + controller
//! + allocation) and the whole paper scenario (60 s at 1 kHz), per controller.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use quad_control::{build_controller, ControllerKind, FlightState, Trajectory};
use quad_model::{Quadrotor, VehicleState, Wind, WindModel};
use quad_sim::{simulate, RecordOptions, Scenario};

fn closed_loop_step(c: &mut Criterion) {
    let scenario = Scenario::paper();
    let model = Quadrotor::new(scenario.vehicle.clone()).expect("valid vehicle");
    for kind in ControllerKind::ALL {
        let mut controller = build_controller(kind, &scenario.gains, &scenario.vehicle).expect("valid gains");
        let mut wind = Wind::new(scenario.wind.clone());
        let start = scenario.trajectory.reference(0.0);
        let mut state = VehicleState::hover(&scenario.vehicle, start.position_m, 0.0);
        let mut t = 24.0;
        let dt = scenario.dt_s;
        c.bench_function(&format!("closed_loop_step/{kind}"), |b| {
            b.iter(|| {
                let reference = scenario.trajectory.reference(t);
                let wind_mps = wind.velocity_mps(t, dt);
                let out = controller
                    .update(&FlightState::from(&state), &reference, dt)
                    .expect("finite");
                state = model.step(&state, &out.allocation.rotor_thrusts_n, &wind_mps, dt);
                t += dt;
                // Keep the vehicle near the trajectory so every iteration is a typical step.
                if t > 30.0 {
                    t = 24.0;
                    controller.reset();
                    state = VehicleState::hover(&scenario.vehicle, scenario.trajectory.reference(t).position_m, 0.0);
                }
                black_box(&state);
            });
        });
    }
}

fn paper_scenario(c: &mut Criterion) {
    let scenario = Scenario::paper();
    let mut group = c.benchmark_group("paper_scenario_60s_1khz");
    group.sample_size(20);
    for kind in ControllerKind::ALL {
        group.bench_function(format!("{kind}/metrics_only"), |b| {
            b.iter(|| black_box(simulate(&scenario, kind, RecordOptions { record_every: 0 }).expect("valid")));
        });
        group.bench_function(format!("{kind}/recording_every_step"), |b| {
            b.iter(|| black_box(simulate(&scenario, kind, RecordOptions::default()).expect("valid")));
        });
    }
    group.finish();
}

criterion_group!(benches, closed_loop_step, paper_scenario);
criterion_main!(benches);
