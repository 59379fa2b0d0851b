//! The XML reader (roxmltree: a read-only DOM with the source positions the error messages
//! need).

use std::collections::{BTreeMap, BTreeSet};

use roxmltree::Node;

use super::{
    Adjacent, CommonRoadError, GoalState, Lanelet, Obstacle, ObstacleRole, PlanningProblem,
    Position, Scenario, Shape, State, Value, Version,
};

type Res<T> = Result<T, CommonRoadError>;

/// Where we are: the path for messages and the node for its line.
#[derive(Clone, Copy)]
struct At<'a, 'i> {
    path: &'a str,
    node: Node<'a, 'i>,
}

fn line(node: Node) -> u32 {
    node.document().text_pos_at(node.range().start).row
}

fn fail<T>(at: At, message: impl Into<String>) -> Res<T> {
    Err(CommonRoadError::Element {
        element: at.path.to_string(),
        line: line(at.node),
        message: message.into(),
    })
}

fn elements<'a, 'i>(node: Node<'a, 'i>) -> impl Iterator<Item = Node<'a, 'i>> {
    node.children().filter(|n| n.is_element())
}

/// Children of a container element; text other than whitespace is an error.
fn children<'a, 'i>(at: At<'a, 'i>) -> Res<Vec<Node<'a, 'i>>> {
    for n in at.node.children() {
        if n.is_text() && !n.text().unwrap_or("").trim().is_empty() {
            return fail(
                at,
                format!("unexpected text {:?}", n.text().unwrap_or("").trim()),
            );
        }
    }
    Ok(elements(at.node).collect())
}

fn sub(path: &str, name: &str) -> String {
    format!("{path} > {name}")
}

fn number(at: At) -> Res<f64> {
    let text = at.node.text().unwrap_or("").trim();
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => fail(at, format!("{v} is not a finite number")),
        Err(_) => fail(at, format!("{text:?} is not a number")),
    }
}

fn id_attr(at: At, attr: &str) -> Res<u64> {
    match at.node.attribute(attr) {
        None => fail(at, format!("has no `{attr}` attribute")),
        Some(v) => v.trim().parse::<u64>().or_else(|_| {
            fail(
                at,
                format!("`{attr}` = {v:?} is not a non-negative integer"),
            )
        }),
    }
}

fn unique<'a, 'i>(
    at: At<'a, 'i>,
    name: &str,
    found: &mut Option<Node<'a, 'i>>,
    n: Node<'a, 'i>,
) -> Res<()> {
    if found.is_some() {
        return fail(
            At {
                path: at.path,
                node: n,
            },
            format!("has more than one <{name}>"),
        );
    }
    *found = Some(n);
    Ok(())
}

fn point(at: At) -> Res<[f64; 2]> {
    let (mut x, mut y) = (None, None);
    for c in children(at)? {
        let p = sub(at.path, c.tag_name().name());
        let cat = At { path: &p, node: c };
        match c.tag_name().name() {
            "x" => x = Some(number(cat)?),
            "y" => y = Some(number(cat)?),
            "z" => {
                number(cat)?;
            }
            other => return fail(cat, format!("unknown element <{other}> in a point")),
        }
    }
    match (x, y) {
        (Some(x), Some(y)) => Ok([x, y]),
        _ => fail(at, "a point needs <x> and <y>"),
    }
}

fn value(at: At) -> Res<Value> {
    let (mut exact, mut lo, mut hi) = (None, None, None);
    for c in children(at)? {
        let p = sub(at.path, c.tag_name().name());
        let cat = At { path: &p, node: c };
        match c.tag_name().name() {
            "exact" => exact = Some(number(cat)?),
            "intervalStart" => lo = Some(number(cat)?),
            "intervalEnd" => hi = Some(number(cat)?),
            other => return fail(cat, format!("unknown element <{other}> in a value")),
        }
    }
    match (exact, lo, hi) {
        (Some(v), None, None) => Ok(Value::Exact(v)),
        (None, Some(a), Some(b)) if a <= b => Ok(Value::Interval(a, b)),
        (None, Some(a), Some(b)) => fail(at, format!("interval [{a}, {b}] is empty")),
        _ => fail(
            at,
            "a value is <exact> or <intervalStart> with <intervalEnd>",
        ),
    }
}

fn time_step(at: At, v: f64) -> Res<i64> {
    if v.fract() != 0.0 || v < 0.0 {
        return fail(at, format!("time step {v} is not a non-negative integer"));
    }
    Ok(v as i64)
}

fn shape(at: At, name: &str) -> Res<Shape> {
    match name {
        "rectangle" => {
            let (mut length, mut width, mut orientation, mut center) =
                (None, None, 0.0, [0.0, 0.0]);
            for c in children(at)? {
                let p = sub(at.path, c.tag_name().name());
                let cat = At { path: &p, node: c };
                match c.tag_name().name() {
                    "length" => length = Some(number(cat)?),
                    "width" => width = Some(number(cat)?),
                    "orientation" => orientation = number(cat)?,
                    "center" => center = point(cat)?,
                    other => return fail(cat, format!("unknown element <{other}> in a rectangle")),
                }
            }
            match (length, width) {
                (Some(l), Some(w)) if l > 0.0 && w > 0.0 => Ok(Shape::Rectangle {
                    length: l,
                    width: w,
                    orientation,
                    center,
                }),
                (Some(l), Some(w)) => {
                    fail(at, format!("length {l} and width {w} must be positive"))
                }
                _ => fail(at, "a rectangle needs <length> and <width>"),
            }
        }
        "circle" => {
            let (mut radius, mut center) = (None, [0.0, 0.0]);
            for c in children(at)? {
                let p = sub(at.path, c.tag_name().name());
                let cat = At { path: &p, node: c };
                match c.tag_name().name() {
                    "radius" => radius = Some(number(cat)?),
                    "center" => center = point(cat)?,
                    other => return fail(cat, format!("unknown element <{other}> in a circle")),
                }
            }
            match radius {
                Some(r) if r > 0.0 => Ok(Shape::Circle { radius: r, center }),
                _ => fail(at, "a circle needs a positive <radius>"),
            }
        }
        "polygon" => {
            let mut pts = Vec::new();
            for (i, c) in children(at)?.into_iter().enumerate() {
                let p = format!("{} > point[{i}]", at.path);
                let cat = At { path: &p, node: c };
                if c.tag_name().name() != "point" {
                    return fail(
                        cat,
                        format!("unknown element <{}> in a polygon", c.tag_name().name()),
                    );
                }
                pts.push(point(cat)?);
            }
            if pts.len() < 3 {
                return fail(
                    at,
                    format!("a polygon needs at least 3 points, has {}", pts.len()),
                );
            }
            Ok(Shape::Polygon(pts))
        }
        other => fail(at, format!("unknown shape <{other}>")),
    }
}

fn position(at: At) -> Res<Position> {
    let kids = children(at)?;
    if kids.is_empty() {
        return fail(at, "an empty position");
    }
    let first = kids[0].tag_name().name();
    if kids.iter().any(|k| k.tag_name().name() != first) {
        return fail(
            at,
            "a position is one point, or shapes of one kind, or lanelets",
        );
    }
    match first {
        "point" => {
            if kids.len() > 1 {
                return fail(at, "a position has one <point>");
            }
            let p = sub(at.path, "point");
            Ok(Position::Point(point(At {
                path: &p,
                node: kids[0],
            })?))
        }
        "lanelet" => {
            let mut ids = Vec::new();
            for k in kids {
                let p = sub(at.path, "lanelet");
                ids.push(id_attr(At { path: &p, node: k }, "ref")?);
            }
            Ok(Position::Lanelets(ids))
        }
        "rectangle" | "circle" | "polygon" => {
            let mut shapes = Vec::new();
            for (i, k) in kids.into_iter().enumerate() {
                let p = format!("{} > {first}[{i}]", at.path);
                shapes.push(shape(At { path: &p, node: k }, first)?);
            }
            Ok(Position::Shapes(shapes))
        }
        other => fail(at, format!("unknown element <{other}> in a position")),
    }
}

/// A state; `need` lists the fields that must be present.
fn state(at: At, need: &[&str]) -> Res<State> {
    let mut fields: BTreeMap<&str, Node> = BTreeMap::new();
    for c in children(at)? {
        let name = c.tag_name().name();
        let p = sub(at.path, name);
        let cat = At { path: &p, node: c };
        match name {
            "position" | "orientation" | "time" | "velocity" | "acceleration" | "yawRate"
            | "slipAngle" | "steeringAngle" => {
                if fields.insert(name, c).is_some() {
                    return fail(cat, format!("<{name}> is given twice"));
                }
            }
            other => {
                return fail(
                    cat,
                    format!("state variable <{other}> is not supported (position, orientation, time, velocity, acceleration, yawRate, slipAngle, steeringAngle are)"),
                )
            }
        }
    }
    for n in need {
        if !fields.contains_key(n) {
            return fail(at, format!("has no <{n}>"));
        }
    }
    let val = |name: &str| -> Res<Option<Value>> {
        match fields.get(name) {
            None => Ok(None),
            Some(&n) => {
                let p = sub(at.path, name);
                value(At { path: &p, node: n }).map(Some)
            }
        }
    };
    let time = match fields.get("time") {
        Some(&n) => {
            let p = sub(at.path, "time");
            let a = At { path: &p, node: n };
            let v = value(a)?;
            let (lo, hi) = v.bounds();
            time_step(a, lo)?;
            time_step(a, hi)?;
            v
        }
        None => Value::Exact(0.0),
    };
    let position = match fields.get("position") {
        Some(&n) => {
            let p = sub(at.path, "position");
            position(At { path: &p, node: n })?
        }
        None => Position::Shapes(Vec::new()),
    };
    Ok(State {
        time,
        position,
        orientation: val("orientation")?,
        velocity: val("velocity")?,
        acceleration: val("acceleration")?,
        yaw_rate: val("yawRate")?,
        slip_angle: val("slipAngle")?,
        steering_angle: val("steeringAngle")?,
    })
}

struct Notes {
    kinds: BTreeSet<String>,
    list: Vec<String>,
}

impl Notes {
    fn once(&mut self, kind: &str, text: String) {
        if self.kinds.insert(kind.to_string()) {
            self.list.push(text);
        }
    }
}

fn bound(at: At, notes: &mut Notes) -> Res<Vec<[f64; 2]>> {
    let mut pts = Vec::new();
    for c in children(at)? {
        match c.tag_name().name() {
            "point" => {
                let p = format!("{} > point[{}]", at.path, pts.len());
                pts.push(point(At { path: &p, node: c })?);
            }
            "lineMarking" => notes.once(
                "lineMarking",
                "lineMarking: set aside (lane changes are allowed across every marking)".into(),
            ),
            other => {
                let p = sub(at.path, other);
                return fail(
                    At { path: &p, node: c },
                    format!("unknown element <{other}> in a bound"),
                );
            }
        }
    }
    if pts.len() < 2 {
        return fail(
            at,
            format!("a bound needs at least 2 points, has {}", pts.len()),
        );
    }
    Ok(pts)
}

fn adjacent(at: At) -> Res<Adjacent> {
    let id = id_attr(at, "ref")?;
    let same_direction = match at.node.attribute("drivingDir") {
        Some("same") => true,
        Some("opposite") => false,
        Some(v) => {
            return fail(
                at,
                format!("drivingDir = {v:?} is neither \"same\" nor \"opposite\""),
            )
        }
        None => return fail(at, "has no `drivingDir` attribute"),
    };
    Ok(Adjacent { id, same_direction })
}

fn lanelet(node: Node, notes: &mut Notes) -> Res<Lanelet> {
    let top = At {
        path: "lanelet",
        node,
    };
    let id = id_attr(top, "id")?;
    let path = format!("lanelet {id}");
    let at = At { path: &path, node };
    let (mut left, mut right) = (None, None);
    let mut ll = Lanelet {
        id,
        left: Vec::new(),
        right: Vec::new(),
        predecessors: Vec::new(),
        successors: Vec::new(),
        adjacent_left: None,
        adjacent_right: None,
        speed_limit: None,
        line: line(node),
    };
    for c in children(at)? {
        let name = c.tag_name().name();
        let p = sub(&path, name);
        let cat = At { path: &p, node: c };
        match name {
            "leftBound" => unique(at, name, &mut left, c)?,
            "rightBound" => unique(at, name, &mut right, c)?,
            "predecessor" => ll.predecessors.push(id_attr(cat, "ref")?),
            "successor" => ll.successors.push(id_attr(cat, "ref")?),
            "adjacentLeft" => {
                if ll.adjacent_left.is_some() {
                    return fail(cat, "has more than one <adjacentLeft>");
                }
                ll.adjacent_left = Some(adjacent(cat)?);
            }
            "adjacentRight" => {
                if ll.adjacent_right.is_some() {
                    return fail(cat, "has more than one <adjacentRight>");
                }
                ll.adjacent_right = Some(adjacent(cat)?);
            }
            "speedLimit" => ll.speed_limit = Some(number(cat)?),
            "laneletType" | "userOneWay" | "userBidirectional" => notes.once(
                name,
                format!("{name}: set aside (every lanelet is taken as a lane for cars)"),
            ),
            "trafficSignRef" => notes.once(
                name,
                "trafficSignRef: set aside (traffic signs are not enforced)".into(),
            ),
            "stopLine" | "trafficLightRef" => {
                return fail(
                    cat,
                    format!("<{name}> is not supported: the closed loop cannot stop for it"),
                )
            }
            other => return fail(cat, format!("unknown element <{other}> in a lanelet")),
        }
    }
    let (Some(l), Some(r)) = (left, right) else {
        let missing = if left.is_none() {
            "leftBound"
        } else {
            "rightBound"
        };
        return fail(
            at,
            format!("has no <{missing}>: a lanelet needs both bounds"),
        );
    };
    let lp = sub(&path, "leftBound");
    let rp = sub(&path, "rightBound");
    ll.left = bound(At { path: &lp, node: l }, notes)?;
    ll.right = bound(At { path: &rp, node: r }, notes)?;
    if ll.left.len() != ll.right.len() {
        return fail(
            at,
            format!(
                "leftBound has {} points and rightBound {}: CommonRoad pairs them",
                ll.left.len(),
                ll.right.len()
            ),
        );
    }
    Ok(ll)
}

fn obstacle(node: Node, tag: &str, notes: &mut Notes) -> Res<Obstacle> {
    let top = At { path: tag, node };
    let id = id_attr(top, "id")?;
    let path = format!("{tag} {id}");
    let at = At { path: &path, node };
    let mut role = match tag {
        "staticObstacle" => Some(ObstacleRole::Static),
        "dynamicObstacle" => Some(ObstacleRole::Dynamic),
        _ => None,
    };
    let (mut kind, mut shape_node, mut initial, mut traj) = (None, None, None, None);
    for c in children(at)? {
        let name = c.tag_name().name();
        let p = sub(&path, name);
        let cat = At { path: &p, node: c };
        match name {
            "role" if tag == "obstacle" => {
                role = Some(match c.text().unwrap_or("").trim() {
                    "static" => ObstacleRole::Static,
                    "dynamic" => ObstacleRole::Dynamic,
                    v => {
                        return fail(
                            cat,
                            format!("role {v:?} is neither \"static\" nor \"dynamic\""),
                        )
                    }
                })
            }
            "type" => kind = Some(c.text().unwrap_or("").trim().to_string()),
            "shape" => unique(at, name, &mut shape_node, c)?,
            "initialState" => unique(at, name, &mut initial, c)?,
            "trajectory" => unique(at, name, &mut traj, c)?,
            "initialSignalState" | "signalSeries" => notes.once(
                name,
                format!("{name}: set aside (turn and brake signals are not used)"),
            ),
            "occupancySet" | "probabilityDistribution" => {
                return fail(
                    cat,
                    format!("<{name}> is not supported: an obstacle needs a recorded <trajectory>"),
                )
            }
            other => return fail(cat, format!("unknown element <{other}> in an obstacle")),
        }
    }
    let Some(role) = role else {
        return fail(at, "has no <role>");
    };
    let Some(kind) = kind else {
        return fail(at, "has no <type>");
    };
    let Some(shape_node) = shape_node else {
        return fail(at, "has no <shape>: an obstacle needs a rectangle");
    };
    let sp = sub(&path, "shape");
    let sat = At {
        path: &sp,
        node: shape_node,
    };
    let kids = children(sat)?;
    if kids.len() != 1 || kids[0].tag_name().name() != "rectangle" {
        let what: Vec<&str> = kids.iter().map(|k| k.tag_name().name()).collect();
        return fail(
            sat,
            format!("the shape is {what:?}: only one <rectangle> is supported"),
        );
    }
    let rp = sub(&sp, "rectangle");
    let Shape::Rectangle {
        length,
        width,
        orientation,
        center,
    } = shape(
        At {
            path: &rp,
            node: kids[0],
        },
        "rectangle",
    )?
    else {
        unreachable!("a rectangle")
    };
    if orientation != 0.0 || center != [0.0, 0.0] {
        return fail(
            sat,
            "a rectangle offset from the obstacle's position is not supported",
        );
    }
    let Some(initial) = initial else {
        return fail(at, "has no <initialState>");
    };
    let ip = sub(&path, "initialState");
    let initial = state(
        At {
            path: &ip,
            node: initial,
        },
        &["position", "orientation", "time"],
    )?;
    if initial.position.center().is_none() {
        return fail(
            At {
                path: &ip,
                node: at.node,
            },
            "an obstacle's position must be a point or one shape",
        );
    }
    let mut trajectory = Vec::new();
    match (role, traj) {
        (ObstacleRole::Static, Some(t)) => {
            let tp = sub(&path, "trajectory");
            return fail(
                At { path: &tp, node: t },
                "a static obstacle has no trajectory",
            );
        }
        (ObstacleRole::Dynamic, None) => {
            return fail(at, "a dynamic obstacle needs a <trajectory>");
        }
        (ObstacleRole::Dynamic, Some(t)) => {
            let tp = sub(&path, "trajectory");
            let tat = At { path: &tp, node: t };
            let mut last = initial.time.nominal();
            for (i, s) in children(tat)?.into_iter().enumerate() {
                let p = format!("{tp} > state[{i}]");
                let sat = At { path: &p, node: s };
                if s.tag_name().name() != "state" {
                    return fail(
                        sat,
                        format!("unknown element <{}> in a trajectory", s.tag_name().name()),
                    );
                }
                let st = state(sat, &["position", "orientation", "time"])?;
                let Value::Exact(tm) = st.time else {
                    return fail(sat, "a trajectory state needs an exact time");
                };
                if tm <= last {
                    return fail(sat, format!("time step {tm} does not follow {last}"));
                }
                if st.position.center().is_none() {
                    return fail(sat, "an obstacle's position must be a point or one shape");
                }
                last = tm;
                trajectory.push(st);
            }
            if trajectory.is_empty() {
                return fail(tat, "an empty trajectory");
            }
        }
        (ObstacleRole::Static, None) => {}
    }
    Ok(Obstacle {
        id,
        role,
        kind,
        length,
        width,
        initial,
        trajectory,
        line: line(node),
    })
}

fn planning_problem(node: Node) -> Res<PlanningProblem> {
    let top = At {
        path: "planningProblem",
        node,
    };
    let id = id_attr(top, "id")?;
    let path = format!("planningProblem {id}");
    let at = At { path: &path, node };
    let mut initial = None;
    let mut goals = Vec::new();
    for c in children(at)? {
        let name = c.tag_name().name();
        match name {
            "initialState" => {
                let p = sub(&path, name);
                let st = state(
                    At { path: &p, node: c },
                    &["position", "orientation", "time", "velocity"],
                )?;
                if !matches!(st.position, Position::Point(_)) {
                    return fail(
                        At { path: &p, node: c },
                        "the initial position must be one <point>",
                    );
                }
                for (f, v) in [
                    ("orientation", st.orientation),
                    ("velocity", st.velocity),
                    ("yawRate", st.yaw_rate),
                    ("slipAngle", st.slip_angle),
                    ("time", Some(st.time)),
                ] {
                    if let Some(Value::Interval(..)) = v {
                        return fail(
                            At { path: &p, node: c },
                            format!("the initial <{f}> must be exact"),
                        );
                    }
                }
                if initial.replace(st).is_some() {
                    return fail(At { path: &p, node: c }, "has more than one <initialState>");
                }
            }
            "goalState" => {
                let p = format!("{path} > goalState[{}]", goals.len());
                let gat = At { path: &p, node: c };
                let st = state(gat, &["time"])?;
                if st.acceleration.is_some()
                    || st.yaw_rate.is_some()
                    || st.slip_angle.is_some()
                    || st.steering_angle.is_some()
                {
                    return fail(
                        gat,
                        "a goal state holds only time, position, orientation and velocity",
                    );
                }
                let (a, b) = st.time.bounds();
                let position = match st.position {
                    Position::Shapes(ref s) if s.is_empty() => None,
                    Position::Point(_) => {
                        return fail(
                            gat,
                            "a goal position is a region (shapes or lanelets), not a point",
                        )
                    }
                    ref p => Some(p.clone()),
                };
                goals.push(GoalState {
                    time: (a as i64, b as i64),
                    position,
                    orientation: st.orientation.map(|v| v.bounds()),
                    velocity: st.velocity.map(|v| v.bounds()),
                });
            }
            other => {
                let p = sub(&path, other);
                return fail(
                    At { path: &p, node: c },
                    format!("unknown element <{other}> in a planning problem"),
                );
            }
        }
    }
    let Some(initial) = initial else {
        return fail(at, "has no <initialState>");
    };
    if goals.is_empty() {
        return fail(at, "has no <goalState>");
    }
    Ok(PlanningProblem {
        id,
        initial,
        goals,
        line: line(node),
    })
}

/// Parses CommonRoad XML (2018b or 2020a; see the module documentation).
///
/// # Errors
/// Malformed XML, and anything the importer cannot use, named with its element, id and line.
pub fn parse(xml: &str) -> Result<Scenario, CommonRoadError> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| CommonRoadError::Xml(e.to_string()))?;
    let root = doc.root_element();
    let at = At {
        path: "commonRoad",
        node: root,
    };
    if root.tag_name().name() != "commonRoad" {
        return fail(
            At {
                path: root.tag_name().name(),
                node: root,
            },
            "the root element must be <commonRoad>",
        );
    }
    let version = match root.attribute("commonRoadVersion") {
        Some("2018b") => Version::V2018b,
        Some("2020a") => Version::V2020a,
        Some(v) => {
            return fail(
                at,
                format!("commonRoadVersion {v:?} is not supported (2018b and 2020a are)"),
            )
        }
        None => return fail(at, "has no commonRoadVersion attribute"),
    };
    let benchmark_id = match root.attribute("benchmarkID") {
        Some(v) => v.to_string(),
        None => return fail(at, "has no benchmarkID attribute"),
    };
    let time_step = match root
        .attribute("timeStepSize")
        .map(|v| v.trim().parse::<f64>())
    {
        Some(Ok(v)) if v > 0.0 && v.is_finite() => v,
        Some(_) => {
            return fail(
                at,
                format!(
                    "timeStepSize = {:?} must be a positive number",
                    root.attribute("timeStepSize").unwrap_or("")
                ),
            )
        }
        None => return fail(at, "has no timeStepSize attribute"),
    };
    let mut notes = Notes {
        kinds: BTreeSet::new(),
        list: Vec::new(),
    };
    let mut sc = Scenario {
        version,
        benchmark_id,
        time_step,
        lanelets: Vec::new(),
        obstacles: Vec::new(),
        planning_problems: Vec::new(),
        notes: Vec::new(),
    };
    for c in children(at)? {
        let name = c.tag_name().name();
        match name {
            "lanelet" => sc.lanelets.push(lanelet(c, &mut notes)?),
            "obstacle" | "staticObstacle" | "dynamicObstacle" => {
                sc.obstacles.push(obstacle(c, name, &mut notes)?)
            }
            "planningProblem" => sc.planning_problems.push(planning_problem(c)?),
            "location" | "scenarioTags" => notes.once(name, format!("{name}: set aside")),
            "trafficSign" => {
                let id = c.attribute("id").unwrap_or("?");
                notes.list.push(format!(
                    "trafficSign {id}: set aside (traffic signs are not enforced)"
                ));
            }
            "trafficLight" | "intersection" => {
                let id = c.attribute("id").unwrap_or("?");
                let p = format!("{name} {id}");
                return fail(
                    At { path: &p, node: c },
                    format!(
                        "<{name}> is not supported: the closed loop drives highways without them"
                    ),
                );
            }
            other => {
                let p = sub("commonRoad", other);
                return fail(
                    At { path: &p, node: c },
                    format!("unknown element <{other}>"),
                );
            }
        }
    }
    sc.notes = notes.list;
    check_references(&sc)?;
    Ok(sc)
}

/// Ids are unique per kind and every reference names an existing lanelet.
fn check_references(sc: &Scenario) -> Res<()> {
    let at_line = |path: String, l: u32, message: String| CommonRoadError::Element {
        element: path,
        line: l,
        message,
    };
    let mut ids = BTreeSet::new();
    for l in &sc.lanelets {
        if !ids.insert(l.id) {
            return Err(at_line(
                format!("lanelet {}", l.id),
                l.line,
                "the id is used twice".into(),
            ));
        }
    }
    for l in &sc.lanelets {
        let refs = l
            .predecessors
            .iter()
            .map(|&r| ("predecessor", r))
            .chain(l.successors.iter().map(|&r| ("successor", r)))
            .chain(l.adjacent_left.iter().map(|a| ("adjacentLeft", a.id)))
            .chain(l.adjacent_right.iter().map(|a| ("adjacentRight", a.id)));
        for (what, r) in refs {
            if !ids.contains(&r) {
                return Err(at_line(
                    format!("lanelet {} > {what}", l.id),
                    l.line,
                    format!("refers to lanelet {r}, which does not exist"),
                ));
            }
        }
    }
    let mut obs = BTreeSet::new();
    for o in &sc.obstacles {
        if !obs.insert(o.id) {
            return Err(at_line(
                format!("obstacle {}", o.id),
                o.line,
                "the id is used twice".into(),
            ));
        }
    }
    for p in &sc.planning_problems {
        for (i, g) in p.goals.iter().enumerate() {
            if let Some(Position::Lanelets(refs)) = &g.position {
                for r in refs {
                    if !ids.contains(r) {
                        return Err(at_line(
                            format!("planningProblem {} > goalState[{i}] > position", p.id),
                            p.line,
                            format!("refers to lanelet {r}, which does not exist"),
                        ));
                    }
                }
            }
        }
    }
    Ok(())
}
