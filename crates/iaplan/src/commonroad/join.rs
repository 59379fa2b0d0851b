//! Joining a lanelet network into §14 roads.
//!
//! 1. **Roads.** Lanelets linked by a same-direction neighbour (`adjacentLeft/Right` with
//!    `drivingDir="same"`) or by a successor/predecessor belong to one road; each connected
//!    group is one [`JoinedRoad`]. Opposite-direction neighbours are another road.
//! 2. **Lanes.** A lane is a chain of lanelets, each the continuation of the one before:
//!    `a → b` when `b` is among `a`'s successors (or `a` among `b`'s predecessors) and each is
//!    the other's best match — nearest end-to-start centre points plus 10 m per radian of
//!    heading change, so at a fork the lanelet going straight on continues the lane and the
//!    one turning away begins a new lane (an exit), and at a merge the lanelet that joins
//!    ends its lane (an on-ramp).
//! 3. **Reference line.** The longest lane's centre line (midpoints of the paired bound
//!    points; repeated points dropped), resampled every ≈10 m along its length and passed
//!    to [`ReferenceLine::through`]. Resampling smooths the kinks of the recorded polylines;
//!    [`JoinedRoad::reference_deviation`] is how far the line strays from that centre line.
//! 4. **Lane geometry.** Every bound point of every lane is projected to `(s, d)`; the lane's
//!    samples are the union of its two bounds' stations, with `center = (d_left + d_right)/2`
//!    and `width = d_left − d_right` there (each bound interpolated linearly in `(s, d)`).
//!    The lane begins at its first sample and ends at its last; a lane drawn down to zero
//!    width (a taper) begins or ends where it is [`MIN_TAPER_WIDTH`] wide.
//! 5. **Detaching.** A lanelet at the start or end of a lane whose bounds run backwards along
//!    the reference line (an on-ramp arriving at right angles, an exit curling back) cannot
//!    be described by offsets from it; it is detached and joined, with the lanelets linked to
//!    it, into a road of its own, and the successor link between the two roads is listed in
//!    [`RoadNetwork::links`]. Such a lanelet in the middle of a lane is an error.
//! 6. **Numbering.** Lanes that exist at the same stations are ordered by their offsets
//!    there; lanes never side by side by their mean offset; the result is checked by
//!    [`Road::new`] (lane `k + 1` left of lane `k` wherever both exist).
//!
//! Lanelets are represented exactly at the bound points: a bound point lies on its lane's
//! edge; between points the edge is linear in `(s, d)`, not in the world (the tests measure
//! the difference on the shared scenarios).

use std::collections::BTreeMap;

use super::{CommonRoadError, Lanelet, Scenario};
use crate::road::{Lane, LaneSample, ReferenceLine, Road};

/// Spacing of the reference line's points along the centre line it follows \[m\].
pub const REFERENCE_SPACING: f64 = 10.0;

/// Points closer than this to the previous one are dropped from a polyline \[m\].
const DEDUP: f64 = 0.01;

/// A bound point up to this much behind the one before it (along the reference line) is
/// noise in the recording and dropped; further back, the lanelet runs backwards \[m\].
pub const BACKWARDS_TOLERANCE: f64 = 0.05;

/// One lanelet's stretch of its lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneletSpan {
    /// Lanelet id.
    pub id: u64,
    /// Station of its first bound point \[m\].
    pub start: f64,
    /// Station of its last bound point \[m\].
    pub end: f64,
}

/// One road made of lanelets.
#[derive(Debug, Clone, PartialEq)]
pub struct JoinedRoad {
    /// The road.
    pub road: Road,
    /// Per lane (index from the right), its lanelets in driving order.
    pub lanes: Vec<Vec<LaneletSpan>>,
    /// The lanelets whose centre line the reference line follows.
    pub reference_lanelets: Vec<u64>,
    /// Largest distance of those lanelets' centre points from the reference line \[m\].
    pub reference_deviation: f64,
}

impl JoinedRoad {
    /// The lane a lanelet belongs to.
    pub fn lane_of(&self, lanelet: u64) -> Option<usize> {
        self.lanes
            .iter()
            .position(|l| l.iter().any(|sp| sp.id == lanelet))
    }
}

/// All roads of a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadNetwork {
    /// Roads: the connected groups ordered by their smallest lanelet id, each followed by
    /// the roads of the lanelets detached from it.
    pub roads: Vec<JoinedRoad>,
    /// Successor links `(from, to)` between lanelets of different roads (where an on-ramp
    /// detached from the road it merges into continues).
    pub links: Vec<(u64, u64)>,
}

impl RoadNetwork {
    /// `(road, lane)` of a lanelet.
    pub fn lane_of(&self, lanelet: u64) -> Option<(usize, usize)> {
        self.roads
            .iter()
            .enumerate()
            .find_map(|(r, jr)| jr.lane_of(lanelet).map(|k| (r, k)))
    }

    /// The road holding a lanelet.
    pub fn road_of(&self, lanelet: u64) -> Option<&JoinedRoad> {
        self.lane_of(lanelet).map(|(r, _)| &self.roads[r])
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn dedup(points: impl IntoIterator<Item = [f64; 2]>) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    for p in points {
        if out.last().is_none_or(|q| dist(*q, p) >= DEDUP) {
            out.push(p);
        }
    }
    out
}

/// Heading of a polyline over its first (`from_end = false`) or last `span` metres.
fn heading(poly: &[[f64; 2]], span: f64, from_end: bool) -> f64 {
    let pts: Vec<[f64; 2]> = if from_end {
        poly.iter().rev().copied().collect()
    } else {
        poly.to_vec()
    };
    let a = pts[0];
    let mut b = pts[pts.len() - 1];
    let mut acc = 0.0;
    for w in pts.windows(2) {
        acc += dist(w[0], w[1]);
        if acc >= span {
            b = w[1];
            break;
        }
    }
    let h = (b[1] - a[1]).atan2(b[0] - a[0]);
    if from_end {
        // The direction of travel is from b to a.
        (a[1] - b[1]).atan2(a[0] - b[0])
    } else {
        h
    }
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let mut d = (a - b) % std::f64::consts::TAU;
    if d > std::f64::consts::PI {
        d -= std::f64::consts::TAU;
    }
    if d < -std::f64::consts::PI {
        d += std::f64::consts::TAU;
    }
    d.abs()
}

/// How well `b` continues `a` (smaller is better).
fn continuation_score(a: &Lanelet, b: &Lanelet) -> f64 {
    let ca = dedup(a.center());
    let cb = dedup(b.center());
    let gap = dist(ca[ca.len() - 1], cb[0]);
    let turn = angle_diff(heading(&ca, 10.0, true), heading(&cb, 10.0, false));
    gap + 10.0 * turn
}

fn resample(poly: &[[f64; 2]], spacing: f64) -> Vec<[f64; 2]> {
    let mut cum = vec![0.0];
    for w in poly.windows(2) {
        cum.push(cum[cum.len() - 1] + dist(w[0], w[1]));
    }
    let total = cum[cum.len() - 1];
    let n = ((total / spacing).ceil() as usize).max(1);
    let mut out = Vec::with_capacity(n + 1);
    let mut j = 0;
    for i in 0..=n {
        let t = total * i as f64 / n as f64;
        while j + 2 < cum.len() && cum[j + 1] < t {
            j += 1;
        }
        let seg = cum[j + 1] - cum[j];
        let w = if seg > 0.0 {
            ((t - cum[j]) / seg).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (a, b) = (poly[j], poly[j + 1]);
        out.push([a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])]);
    }
    out
}

/// Lane ends narrower than this are tapers: the lane begins or ends where it is this wide \[m\].
pub const MIN_TAPER_WIDTH: f64 = 0.1;

/// Drops the leading samples narrower than [`MIN_TAPER_WIDTH`] and starts the lane where
/// its width, linear between samples, reaches it.
fn trim_taper(samples: &mut Vec<LaneSample>) {
    let k = samples.iter().position(|x| x.width >= MIN_TAPER_WIDTH);
    let Some(k) = k else {
        samples.clear();
        return;
    };
    if k == 0 {
        return;
    }
    let (a, b) = (samples[k - 1], samples[k]);
    let t = (MIN_TAPER_WIDTH - a.width) / (b.width - a.width);
    let first = LaneSample {
        s: a.s + t * (b.s - a.s),
        center: a.center + t * (b.center - a.center),
        width: MIN_TAPER_WIDTH,
    };
    samples.drain(..k);
    if (samples[0].s - first.s).abs() > 1e-6 {
        samples.insert(0, first);
    }
}

fn err(msg: String) -> CommonRoadError {
    CommonRoadError::Join(msg)
}

fn ids(chain: &[u64]) -> String {
    let v: Vec<String> = chain.iter().map(|i| i.to_string()).collect();
    v.join(" → ")
}

/// Joins the scenario's lanelets into roads (see the module documentation).
///
/// # Errors
/// A chain of successors that loops, a lanelet that runs backwards along its road's
/// reference line or whose left bound is not left of its right bound, lanes that cross, or
/// a road that [`Road::new`] rejects; each names the lanelets involved.
pub fn join(sc: &Scenario) -> Result<RoadNetwork, CommonRoadError> {
    let by_id: BTreeMap<u64, &Lanelet> = sc.lanelets.iter().map(|l| (l.id, l)).collect();
    // Connected components (union-find over ids).
    let mut parent: BTreeMap<u64, u64> = by_id.keys().map(|&k| (k, k)).collect();
    fn find(p: &mut BTreeMap<u64, u64>, x: u64) -> u64 {
        let mut r = x;
        while p[&r] != r {
            r = p[&r];
        }
        let mut y = x;
        while p[&y] != r {
            let next = p[&y];
            p.insert(y, r);
            y = next;
        }
        r
    }
    let link = |p: &mut BTreeMap<u64, u64>, a: u64, b: u64| {
        let (ra, rb) = (find(p, a), find(p, b));
        if ra != rb {
            p.insert(ra.max(rb), ra.min(rb));
        }
    };
    for l in &sc.lanelets {
        for &s in l.successors.iter().chain(&l.predecessors) {
            link(&mut parent, l.id, s);
        }
        for a in l.adjacent_left.iter().chain(&l.adjacent_right) {
            if a.same_direction {
                link(&mut parent, l.id, a.id);
            }
        }
    }
    let mut groups: BTreeMap<u64, Vec<u64>> = BTreeMap::new();
    for &id in by_id.keys() {
        let r = find(&mut parent, id);
        groups.entry(r).or_default().push(id);
    }
    let mut work: Vec<Vec<u64>> = groups.into_values().rev().collect();
    let mut roads = Vec::new();
    while let Some(members) = work.pop() {
        let (road, detached) = join_road(&by_id, &members)?;
        if detached.len() == members.len() {
            return Err(err(format!(
                "lanelets {} run backwards along their own reference line",
                ids(&members)
            )));
        }
        roads.push(road);
        // The detached lanelets, grouped again by their links among themselves.
        let mut parent: BTreeMap<u64, u64> = detached.iter().map(|&k| (k, k)).collect();
        for &a in &detached {
            let l = by_id[&a];
            let adj = l
                .adjacent_left
                .iter()
                .chain(&l.adjacent_right)
                .filter(|x| x.same_direction)
                .map(|x| x.id);
            for b in l
                .successors
                .iter()
                .chain(&l.predecessors)
                .copied()
                .chain(adj)
            {
                if parent.contains_key(&b) {
                    link(&mut parent, a, b);
                }
            }
        }
        let mut sub: BTreeMap<u64, Vec<u64>> = BTreeMap::new();
        for &id in &detached {
            let r = find(&mut parent, id);
            sub.entry(r).or_default().push(id);
        }
        work.extend(sub.into_values().rev());
    }
    // Successor links between roads.
    let mut net = RoadNetwork {
        roads,
        links: Vec::new(),
    };
    for l in &sc.lanelets {
        for &b in &l.successors {
            let (ra, rb) = (net.lane_of(l.id), net.lane_of(b));
            if ra.map(|x| x.0) != rb.map(|x| x.0) {
                net.links.push((l.id, b));
            }
        }
    }
    Ok(net)
}

/// One road from a connected group, and the lanelets detached from it.
fn join_road(
    by_id: &BTreeMap<u64, &Lanelet>,
    members: &[u64],
) -> Result<(JoinedRoad, Vec<u64>), CommonRoadError> {
    // Continuations: mutual best matches among successor links.
    let succ_of = |a: u64| -> Vec<u64> {
        let mut v: Vec<u64> = by_id[&a]
            .successors
            .iter()
            .copied()
            .filter(|x| members.contains(x))
            .collect();
        for &b in members {
            if by_id[&b].predecessors.contains(&a) && !v.contains(&b) {
                v.push(b);
            }
        }
        v
    };
    let pred_of = |b: u64| -> Vec<u64> {
        let mut v: Vec<u64> = by_id[&b]
            .predecessors
            .iter()
            .copied()
            .filter(|x| members.contains(x))
            .collect();
        for &a in members {
            if by_id[&a].successors.contains(&b) && !v.contains(&a) {
                v.push(a);
            }
        }
        v
    };
    let best = |cands: Vec<u64>, score: &dyn Fn(u64) -> f64| -> Option<u64> {
        cands
            .into_iter()
            .map(|c| (score(c), c))
            .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)))
            .map(|(_, c)| c)
    };
    let mut next: BTreeMap<u64, u64> = BTreeMap::new();
    let mut has_prev: BTreeMap<u64, bool> = members.iter().map(|&m| (m, false)).collect();
    for &a in members {
        let Some(b) = best(succ_of(a), &|b| continuation_score(by_id[&a], by_id[&b])) else {
            continue;
        };
        let back = best(pred_of(b), &|x| continuation_score(by_id[&x], by_id[&b]));
        if back == Some(a) {
            next.insert(a, b);
            has_prev.insert(b, true);
        }
    }
    let mut chains: Vec<Vec<u64>> = Vec::new();
    let mut seen = 0usize;
    for &m in members {
        if has_prev[&m] {
            continue;
        }
        let mut chain = vec![m];
        while let Some(&n) = next.get(chain.last().expect("non-empty")) {
            chain.push(n);
        }
        seen += chain.len();
        chains.push(chain);
    }
    if seen != members.len() {
        let looped: Vec<u64> = members
            .iter()
            .copied()
            .filter(|m| !chains.iter().any(|c| c.contains(m)))
            .collect();
        return Err(err(format!(
            "the successors of lanelets {} form a loop; a road must have a beginning",
            ids(&looped)
        )));
    }
    // The reference line follows the longest chain's centre line.
    let centre = |chain: &[u64]| dedup(chain.iter().flat_map(|id| by_id[id].center()));
    let length = |poly: &[[f64; 2]]| poly.windows(2).map(|w| dist(w[0], w[1])).sum::<f64>();
    let spine = chains
        .iter()
        .max_by(|a, b| {
            length(&centre(a))
                .total_cmp(&length(&centre(b)))
                .then(b[0].cmp(&a[0]))
        })
        .expect("a group has a lanelet")
        .clone();
    let spine_centre = centre(&spine);
    if spine_centre.len() < 2 {
        return Err(err(format!("lanelets {} have no length", ids(&spine))));
    }
    let line =
        ReferenceLine::through(&resample(&spine_centre, REFERENCE_SPACING)).map_err(|e| {
            err(format!(
                "the reference line along the centre of lanelets {}: {e}",
                ids(&spine)
            ))
        })?;
    let reference_deviation = spine_centre
        .iter()
        .map(|p| line.to_frenet(*p).d.abs())
        .fold(0.0, f64::max);
    // A lanelet that runs backwards along this line (an on-ramp arriving at right angles, an
    // exit turning back) cannot be a lane of this road: at the start or end of its chain it
    // is detached and joined into a road of its own; in the middle it is an error.
    let backwards = |id: u64| -> Option<String> {
        let l = by_id[&id];
        for (name, pts) in [("leftBound", &l.left), ("rightBound", &l.right)] {
            let mut last: Option<f64> = None;
            for (i, p) in pts.iter().enumerate() {
                let s = line.to_frenet(*p).s;
                if let Some(q) = last {
                    if s < q - BACKWARDS_TOLERANCE {
                        return Some(format!(
                            "its {name} point {i} is at station {s:.2}, before the previous point's {q:.2}"
                        ));
                    }
                }
                last = Some(last.map_or(s, |q: f64| q.max(s)));
            }
        }
        None
    };
    let mut detached = Vec::new();
    let mut kept_chains = Vec::new();
    for chain in chains {
        let bad: Vec<Option<String>> = chain.iter().map(|&id| backwards(id)).collect();
        let first = bad.iter().position(|b| b.is_none());
        let Some(first) = first else {
            detached.extend(chain.iter().copied());
            continue;
        };
        let last = bad.iter().rposition(|b| b.is_none()).expect("one is fine");
        if let Some(k) = (first..=last).find(|&k| bad[k].is_some()) {
            return Err(err(format!(
                "lanelet {} runs backwards along the reference line of lanelets {}: {}",
                chain[k],
                ids(&spine),
                bad[k].as_deref().unwrap_or("")
            )));
        }
        detached.extend(chain[..first].iter().copied());
        detached.extend(chain[last + 1..].iter().copied());
        kept_chains.push(chain[first..=last].to_vec());
    }
    let chains = kept_chains;
    // Each chain's bounds in (s, d).
    struct Built {
        lane: Lane,
        spans: Vec<LaneletSpan>,
        mean: f64,
    }
    let mut built = Vec::new();
    for chain in &chains {
        let frenet_bound =
            |left: bool| -> Result<(Vec<[f64; 2]>, Vec<LaneletSpan>), CommonRoadError> {
                let mut out: Vec<[f64; 2]> = Vec::new();
                let mut spans = Vec::new();
                let mut last_world: Option<[f64; 2]> = None;
                for id in chain {
                    let l = by_id[id];
                    let pts = if left { &l.left } else { &l.right };
                    let mut first = None;
                    let mut lastf = None;
                    for p in pts.iter() {
                        if last_world.is_some_and(|q| dist(q, *p) < DEDUP) {
                            continue;
                        }
                        last_world = Some(*p);
                        let f = line.to_frenet(*p);
                        if out.last().is_some_and(|prev| f.s <= prev[0]) {
                            // Within BACKWARDS_TOLERANCE (checked above): noise in the recorded
                            // points; the lane keeps its stations increasing.
                            continue;
                        }
                        first.get_or_insert(f.s);
                        lastf = Some(f.s);
                        out.push([f.s, f.d]);
                    }
                    if let (Some(a), Some(b)) = (first, lastf) {
                        spans.push(LaneletSpan {
                            id: *id,
                            start: a,
                            end: b,
                        });
                    }
                }
                Ok((out, spans))
            };
        let (lb, spans) = frenet_bound(true)?;
        let (rb, _) = frenet_bound(false)?;
        if lb.len() < 2 || rb.len() < 2 {
            return Err(err(format!("lanelets {} have no length", ids(chain))));
        }
        let interp = |b: &[[f64; 2]], s: f64| -> f64 {
            if s <= b[0][0] {
                return b[0][1];
            }
            if s >= b[b.len() - 1][0] {
                return b[b.len() - 1][1];
            }
            let k = b.partition_point(|p| p[0] <= s);
            let (p, q) = (b[k - 1], b[k]);
            p[1] + (s - p[0]) / (q[0] - p[0]) * (q[1] - p[1])
        };
        let mut stations: Vec<f64> = lb.iter().chain(&rb).map(|p| p[0]).collect();
        stations.sort_by(f64::total_cmp);
        let mut st: Vec<f64> = Vec::with_capacity(stations.len());
        for s in stations {
            if st.last().is_none_or(|&q| s - q > 1e-3) {
                st.push(s);
            }
        }
        let mut samples: Vec<LaneSample> = st
            .iter()
            .map(|&s| {
                let (dl, dr) = (interp(&lb, s), interp(&rb, s));
                LaneSample {
                    s,
                    center: 0.5 * (dl + dr),
                    width: dl - dr,
                }
            })
            .collect();
        // A lane that tapers in or out (a merge drawn down to zero width) begins or ends
        // where it is MIN_TAPER_WIDTH wide.
        trim_taper(&mut samples);
        samples.reverse();
        trim_taper(&mut samples);
        samples.reverse();
        if samples.len() < 2 {
            return Err(err(format!(
                "lanelets {} are nowhere wider than {MIN_TAPER_WIDTH} m",
                ids(chain)
            )));
        }
        if let Some(bad) = samples.iter().find(|x| x.width <= 0.0) {
            let id = spans
                .iter()
                .find(|sp| sp.start <= bad.s && bad.s <= sp.end)
                .or(spans.last())
                .map_or(chain[0], |sp| sp.id);
            return Err(err(format!(
                "lanelet {id}: its left bound is not left of its right bound at station {:.2} (width {:.3} m)",
                bad.s, bad.width
            )));
        }
        let mean = samples.iter().map(|x| x.center).sum::<f64>() / samples.len() as f64;
        let lane = Lane {
            start: samples[0].s,
            end: samples[samples.len() - 1].s,
            samples,
        };
        built.push(Built { lane, spans, mean });
    }
    // Order: lanes side by side by their offsets where they overlap; a Kahn sort with the
    // mean offset as the tie-break.
    let n = built.len();
    let mut right_of: Vec<Vec<usize>> = vec![Vec::new(); n]; // i right of j ⇒ j in right_of[i]
    let mut indeg = vec![0usize; n];
    for i in 0..n {
        for j in 0..n {
            if i == j {
                continue;
            }
            let (a, b) = (&built[i].lane, &built[j].lane);
            let lo = a.start.max(b.start);
            let hi = a.end.min(b.end);
            if hi - lo <= 0.5 {
                continue;
            }
            let mid = 0.5 * (lo + hi);
            if a.center_at(mid) < b.center_at(mid) - 1e-6 {
                right_of[i].push(j);
                indeg[j] += 1;
            }
        }
    }
    let mut order = Vec::with_capacity(n);
    let mut done = vec![false; n];
    for _ in 0..n {
        let pick = (0..n)
            .filter(|&i| !done[i] && indeg[i] == 0)
            .min_by(|&x, &y| built[x].mean.total_cmp(&built[y].mean).then(x.cmp(&y)));
        let Some(i) = pick else {
            let rest: Vec<String> = (0..n)
                .filter(|&i| !done[i])
                .map(|i| ids(&chains[i]))
                .collect();
            return Err(err(format!(
                "the lanes of lanelets [{}] cross each other",
                rest.join("], [")
            )));
        };
        done[i] = true;
        order.push(i);
        for &j in &right_of[i] {
            indeg[j] -= 1;
        }
    }
    let lanes: Vec<Lane> = order.iter().map(|&i| built[i].lane.clone()).collect();
    let spans: Vec<Vec<LaneletSpan>> = order.iter().map(|&i| built[i].spans.clone()).collect();
    let road = Road::new(line, lanes).map_err(|e| {
        let text = e.to_string();
        let which: Vec<String> = spans
            .iter()
            .enumerate()
            .filter(|(k, _)| text.contains(&format!("lanes[{k}]")))
            .map(|(k, s)| {
                format!(
                    "lane {k} = lanelets {}",
                    ids(&s.iter().map(|x| x.id).collect::<Vec<_>>())
                )
            })
            .collect();
        err(format!("{text} ({})", which.join("; ")))
    })?;
    Ok((
        JoinedRoad {
            road,
            lanes: spans,
            reference_lanelets: spine,
            reference_deviation,
        },
        detached,
    ))
}
