//! The built-in SUMO scenario: a straight three-lane highway made with `netgenerate`, the
//! traffic's vehicle types and flows, and the `.sumocfg` that ties them together.
//!
//! The highway is one edge `A0B0` of `length_m` from x = 0 to x = `length_m` along +x
//! (netgenerate's two-node grid, whose opposite edge `B0A0` carries no traffic), lanes
//! `lane_width_m` wide, speed limit 130 km/h.
//!
//! Traffic: Poisson flows (`period="exp(λ)"`) entering at x = 0 in the freest lane at their
//! desired speed, with `λ` from the density: `density` vehicles per km and lane at the mean
//! desired speed. The mix: 85 % cars (4.8 × 1.9 m, desired speed factor normal around 0.85 of
//! the limit, sd 0.1, clipped to [0.55, 1.0], so 72–130 km/h, mean 110 km/h) and 15 % trucks
//! (12 × 2.5 m, 90 km/h). Both follow SUMO's defaults (Krauss with σ = 0.5, LC2013), except
//! that they may overtake on the right (`lcOvertakeRight="1"`): the planner does too, and
//! with the rule on, SUMO's cars slow down for any slower vehicle in the lane to their left,
//! which is a different question from the ego's courtesy. The seed (`sumo --seed`) draws the
//! arrivals and every vehicle's desired speed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::process::{run_tool, SumoError};

/// The edge the built-in highway's traffic and ego drive on.
pub const EDGE: &str = "A0B0";
/// The ego's route id (in the route file).
pub const EGO_ROUTE: &str = "r_ego";
/// The ego's vehicle type id (at its insertion, like the reference car).
pub const EGO_TYPE: &str = "ego";
/// The ego's vehicle type once the planner drives it: the planner's top speed.
pub const EGO_CONTROLLED_TYPE: &str = "ego_controlled";
/// The SUMO-driven reference car's vehicle type id.
pub const REFERENCE_TYPE: &str = "reference";
/// The reference car with SUMO's default passenger acceleration and deceleration.
pub const REFERENCE_DEFAULT_TYPE: &str = "reference_default";

/// The built-in truck's length \[m\].
pub const TRUCK_LENGTH_M: f64 = 12.0;
/// The built-in truck's width \[m\].
pub const TRUCK_WIDTH_M: f64 = 2.5;

/// The built-in highway and its traffic.
#[derive(Debug, Clone, PartialEq)]
pub struct Highway {
    /// Length \[m\].
    pub length_m: f64,
    /// Lanes.
    pub lanes: usize,
    /// Lane width \[m\].
    pub lane_width_m: f64,
    /// Speed limit \[m/s\].
    pub speed_limit: f64,
    /// Traffic density \[vehicles per km and lane\].
    pub density: f64,
    /// Share of trucks.
    pub truck_share: f64,
}

impl Default for Highway {
    fn default() -> Self {
        Self {
            length_m: 3000.0,
            lanes: 3,
            lane_width_m: 4.0,
            speed_limit: 130.0 / 3.6,
            density: 12.0,
            truck_share: 0.15,
        }
    }
}

/// Mean desired speed of the traffic mix \[m/s\] (for the inflow).
pub fn mean_desired_speed(h: &Highway) -> f64 {
    let car = 0.85 * h.speed_limit;
    let truck = 25.0f64.min(h.speed_limit);
    (1.0 - h.truck_share) * car + h.truck_share * truck
}

impl Highway {
    /// Checks the flags, naming the bad one.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.length_m >= 500.0 && self.length_m <= 100_000.0) {
            return Err(format!(
                "invalid --length = {}: must lie in [500, 100000] m",
                self.length_m
            ));
        }
        if !(1..=6).contains(&self.lanes) {
            return Err(format!(
                "invalid --lanes = {}: must lie in 1..=6",
                self.lanes
            ));
        }
        if !(self.lane_width_m >= 2.5 && self.lane_width_m <= 5.0) {
            return Err(format!(
                "invalid --lane-width = {}: must lie in [2.5, 5] m",
                self.lane_width_m
            ));
        }
        if !(self.density >= 0.0 && self.density <= 60.0) {
            return Err(format!(
                "invalid --density = {}: must lie in [0, 60] vehicles per km and lane",
                self.density
            ));
        }
        Ok(())
    }

    /// Vehicles per second entering (all lanes).
    pub fn inflow_per_s(&self) -> f64 {
        self.density * self.lanes as f64 * mean_desired_speed(self) / 1000.0
    }
}

/// The files of a built-in scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Files {
    /// The network.
    pub net: PathBuf,
    /// Vehicle types, routes and flows.
    pub routes: PathBuf,
    /// The configuration.
    pub config: PathBuf,
}

/// The ego's vehicle as SUMO is told it (also the reference car's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoType {
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
    /// Desired speed \[m/s\] (the maximum speed of the type, so that the ego and the
    /// reference car are inserted alike; the ego's is raised once it is controlled).
    pub desired_speed: f64,
    /// The planner's top speed \[m/s\].
    pub max_speed: f64,
    /// Highest acceleration \[m/s²\].
    pub accel: f64,
    /// Highest planned deceleration \[m/s²\].
    pub decel: f64,
    /// Emergency deceleration \[m/s²\].
    pub emergency_decel: f64,
}

impl EgoType {
    /// The planner's vehicle `p` at `desired_speed`.
    pub fn of(p: &crate::vehicle::VehicleParams, desired_speed: f64) -> Self {
        Self {
            length: p.length,
            width: p.width,
            desired_speed,
            max_speed: p.vx_max,
            accel: p.a_max,
            decel: -p.a_min,
            emergency_decel: p.a_brake_max,
        }
    }
}

/// The route file: the types, the ego's route and the flows until `end_s`.
pub fn routes_xml(h: &Highway, ego: &EgoType, end_s: f64) -> String {
    let mut s = String::new();
    s.push_str("<routes>\n");
    let _ = writeln!(
        s,
        "  <vType id=\"car\" vClass=\"passenger\" length=\"4.8\" width=\"1.9\" minGap=\"2.5\" \
         accel=\"2.6\" decel=\"4.5\" sigma=\"0.5\" speedFactor=\"normc(0.85,0.1,0.55,1.0)\" \
         lcOvertakeRight=\"1\" probability=\"{:.3}\"/>",
        1.0 - h.truck_share
    );
    let _ = writeln!(
        s,
        "  <vType id=\"truck\" vClass=\"truck\" length=\"{TRUCK_LENGTH_M}\" width=\"{TRUCK_WIDTH_M}\" minGap=\"2.5\" \
         maxSpeed=\"25\" accel=\"1.3\" decel=\"4\" sigma=\"0.5\" \
         speedFactor=\"normc(1,0.05,0.9,1.1)\" lcOvertakeRight=\"1\" probability=\"{:.3}\"/>",
        h.truck_share
    );
    // The ego and the reference car: the same vehicle (size, desired speed, the planner's
    // acceleration bounds as SUMO's accel/decel, its emergency braking as emergencyDecel);
    // SUMO's followers judge their safe speed by the leader's decel.
    for (id, vmax, extra) in [
        (EGO_TYPE, ego.desired_speed, "sigma=\"0\" color=\"0,0,1\""),
        (
            EGO_CONTROLLED_TYPE,
            ego.max_speed,
            "sigma=\"0\" color=\"0,0,1\"",
        ),
        (
            REFERENCE_TYPE,
            ego.desired_speed,
            "lcOvertakeRight=\"1\" color=\"1,0,1\"",
        ),
    ] {
        let _ = writeln!(
            s,
            "  <vType id=\"{id}\" vClass=\"passenger\" length=\"{}\" width=\"{}\" \
             maxSpeed=\"{vmax}\" speedFactor=\"1\" accel=\"{}\" decel=\"{}\" emergencyDecel=\"{}\" {extra}/>",
            ego.length, ego.width, ego.accel, ego.decel, ego.emergency_decel
        );
    }
    let _ = writeln!(
        s,
        "  <vType id=\"{REFERENCE_DEFAULT_TYPE}\" vClass=\"passenger\" length=\"{}\" width=\"{}\" \
         maxSpeed=\"{}\" speedFactor=\"1\" lcOvertakeRight=\"1\" color=\"1,0,1\"/>",
        ego.length, ego.width, ego.desired_speed
    );
    let _ = writeln!(s, "  <route id=\"{EGO_ROUTE}\" edges=\"{EDGE}\"/>");
    let rate = h.inflow_per_s();
    if rate > 0.0 {
        s.push_str("  <vTypeDistribution id=\"mix\" vTypes=\"car truck\"/>\n");
        let _ = writeln!(
            s,
            "  <flow id=\"traffic\" type=\"mix\" route=\"{EGO_ROUTE}\" begin=\"0\" end=\"{end_s}\" \
             period=\"exp({rate:.6})\" departLane=\"free\" departSpeed=\"desired\" departPos=\"base\"/>"
        );
    }
    s.push_str("</routes>\n");
    s
}

/// The configuration file.
pub fn config_xml(files: &Files) -> String {
    let name = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    format!(
        "<configuration>\n  <input>\n    <net-file value=\"{}\"/>\n    <route-files value=\"{}\"/>\n  </input>\n</configuration>\n",
        name(&files.net),
        name(&files.routes)
    )
}

/// Writes the built-in highway's network (with `netgenerate`), routes and configuration into
/// `dir`.
pub fn write_builtin(
    netgenerate: &Path,
    dir: &Path,
    h: &Highway,
    ego: &EgoType,
    end_s: f64,
) -> Result<Files, SumoError> {
    let file_err = |p: &Path| {
        let p = p.display().to_string();
        move |e| SumoError::File { path: p, source: e }
    };
    std::fs::create_dir_all(dir).map_err(file_err(dir))?;
    let files = Files {
        net: dir.join("highway.net.xml"),
        routes: dir.join("highway.rou.xml"),
        config: dir.join("highway.sumocfg"),
    };
    let args: Vec<String> = [
        "--grid",
        "--grid.x-number",
        "2",
        "--grid.y-number",
        "1",
        "--grid.length",
        &format!("{}", h.length_m),
        "--default.lanenumber",
        &h.lanes.to_string(),
        "--default.lanewidth",
        &format!("{}", h.lane_width_m),
        "--default.speed",
        &format!("{}", h.speed_limit),
        "--no-turnarounds",
        "true",
        "--no-warnings",
        "true",
        "-o",
        &files.net.display().to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    run_tool(netgenerate, &args)?;
    crate::io::write_atomic(&files.routes, routes_xml(h, ego, end_s).as_bytes())
        .map_err(file_err(&files.routes))?;
    crate::io::write_atomic(&files.config, config_xml(&files).as_bytes())
        .map_err(file_err(&files.config))?;
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inflow_follows_density() {
        let h = Highway::default();
        // 12 veh/km/lane × 3 lanes × (0.85·36.1·0.85 + 25·0.15) m/s.
        let v = 0.85 * 0.85 * 130.0 / 3.6 + 0.15 * 25.0;
        assert!((h.inflow_per_s() - 12.0 * 3.0 * v / 1000.0).abs() < 1e-12);
        let ego = EgoType::of(&crate::vehicle::VehicleParams::default(), 33.3);
        let xml = routes_xml(&h, &ego, 600.0);
        assert!(xml.contains("decel=\"2\" emergencyDecel=\"6\""));
        assert!(xml.contains("period=\"exp("));
        assert!(xml.contains("<route id=\"r_ego\" edges=\"A0B0\"/>"));
        let none = Highway {
            density: 0.0,
            ..h.clone()
        };
        assert!(!routes_xml(&none, &ego, 600.0).contains("<flow"));
        assert!(Highway {
            density: -1.0,
            ..h.clone()
        }
        .validate()
        .unwrap_err()
        .contains("--density = -1"));
        assert!(Highway { lanes: 0, ..h }
            .validate()
            .unwrap_err()
            .contains("--lanes"));
    }
}
