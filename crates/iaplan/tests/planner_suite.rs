//! A statistical suite over seeded dense two-lane scenes (OMPL-style): one planning call per
//! scene, rates asserted over the whole set. Every returned plan — optimised or fallback —
//! is checked independently against the rectangles of the predicted obstacles and the road.
//! The predictions it is checked against are the planner's own (`Plan::predictions`), which
//! are checked here to differ from the scene's only as documented: capped covariances, and
//! cars behind the ego in its lane slowed, never sped up.

mod common;

use common::check::*;
use iaplan::planner::{PlanStatus, Planner, PlannerSettings, Scene};
use iaplan::scene::generate::dense_two_lane;
use iaplan::service::predict;
use iaplan::vehicle::{self, VehicleParams, THETA, X, Y};

const SCENES: u64 = 200;

#[test]
fn two_hundred_dense_scenes_give_collision_free_plans() {
    let p = VehicleParams::default();
    let settings = PlannerSettings::default();
    let (n, dt) = (settings.formulation.n, settings.formulation.dt);
    let (mut fallbacks, mut collision_free, mut optimal, mut lane_changes) = (0, 0, 0, 0);
    let mut worst = (f64::INFINITY, 0);
    for seed in 0..SCENES {
        let count = 4 + (seed as usize % 17);
        let scene = dense_two_lane(1000 + seed, count);
        let preds = predict(&scene.vehicles, n, dt);
        let mut planner = Planner::new(p, settings.clone()).unwrap();
        let plan = planner
            .plan(&Scene {
                t: 0.0,
                road: &scene.road,
                ego: scene.ego,
                a_prev: 0.0,
                obstacles: &preds,
                desired_speed: scene.desired_speed,
                route_lane: None,
            })
            .unwrap();
        assert!(plan.states.iter().flatten().all(|v| v.is_finite()));
        assert!(plan.inputs.iter().flatten().all(|v| v.is_finite()));
        match plan.status {
            PlanStatus::Fallback => fallbacks += 1,
            PlanStatus::Optimal => optimal += 1,
            PlanStatus::Approximate => {}
        }
        if plan.target_lane != scene.road.nearest_lane(scene.ego[vehicle::Y]) {
            lane_changes += 1;
        }
        // The plan is checked against the predictions it was made for: the scene's, except
        // that a car behind the ego in its lane follows the ego (it may only be slowed).
        assert_eq!(plan.predictions.len(), preds.len());
        let ego_lane_y = scene.road.lanes[scene.road.nearest_lane(scene.ego[Y])].center;
        for (a, b) in plan.predictions.iter().zip(&preds) {
            let follower = (b.poses[0][1] - ego_lane_y).abs() < 2.0 && b.poses[0][0] < scene.ego[X];
            // Covariances are only ever capped (σx ≤ 3 m, σy ≤ 0.3 m by default).
            let (cx, cy) = (settings.max_position_sigma, settings.max_lateral_sigma);
            for (ca, cb) in a.cov.iter().zip(&b.cov) {
                assert_eq!(ca[0], cb[0].min(cx * cx));
                assert_eq!(ca[2], cb[2].min(cy * cy));
                assert!(ca[1].abs() <= cb[1].abs());
            }
            for (k, (pa, pb)) in a.poses.iter().zip(&b.poses).enumerate() {
                assert_eq!((pa[1], pa[2]), (pb[1], pb[2]));
                if follower {
                    assert!(pa[0] <= pb[0] + 1e-9, "seed {seed}: a follower sped up");
                    if k > 0 {
                        assert!(
                            pa[0] >= a.poses[k - 1][0],
                            "seed {seed}: a follower reversed"
                        );
                    }
                } else {
                    assert_eq!(pa[0], pb[0], "seed {seed}: car {} moved", b.id);
                }
            }
        }
        let preds = &plan.predictions;
        // Independent check: rectangles at every step, road edges.
        let mut gap = f64::INFINITY;
        let mut on_road = true;
        for (k, x) in plan.states.iter().enumerate().skip(1) {
            let (s, c) = x[THETA].sin_cos();
            let ego = Rect {
                cx: x[X] + EGO_RECT_OFFSET * c,
                cy: x[Y] + EGO_RECT_OFFSET * s,
                th: x[THETA],
                hl: EGO_LENGTH / 2.0,
                hw: EGO_WIDTH / 2.0,
            };
            let half = 0.5 * (EGO_LENGTH * s.abs() + EGO_WIDTH * c.abs());
            on_road &= ego.cy - half >= ROAD_Y_MIN && ego.cy + half <= ROAD_Y_MAX;
            for o in preds {
                let [ox, oy, oh] = o.poses[k];
                let r = Rect {
                    cx: ox,
                    cy: oy,
                    th: oh,
                    hl: o.length / 2.0,
                    hw: o.width / 2.0,
                };
                gap = gap.min(rect_gap(&ego, &r));
            }
        }
        if let Some(f) = &plan.fallback {
            eprintln!(
                "seed {seed} ({count} cars): {:?} because {:?}",
                f.kind, f.reason
            );
        }
        if gap > 0.0 && on_road {
            collision_free += 1;
        }
        if gap < worst.0 {
            worst = (gap, seed);
        }
    }
    eprintln!(
        "{SCENES} scenes: {optimal} optimal, {fallbacks} fallbacks, {collision_free} collision-free, \
         {lane_changes} lane changes chosen, smallest gap {:.2} m (seed {})",
        worst.0, worst.1
    );
    assert_eq!(
        collision_free, SCENES,
        "every returned plan must be collision-free"
    );
    assert!(
        fallbacks * 20 <= SCENES,
        "fallback rate above 5 %: {fallbacks}/{SCENES}"
    );
}
