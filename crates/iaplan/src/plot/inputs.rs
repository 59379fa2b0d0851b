//! Figure inputs from the files other commands write: Fig. 13/14 from `trace.csv` (SPEC §9,
//! its ego rows and the `target_lane` column) and Fig. 15 from `bench --json`.

use super::{BenchSeries, PlotError, RunSeries};

fn invalid(field: String, value: impl ToString, requirement: &str) -> PlotError {
    PlotError::Invalid {
        field,
        value: value.to_string(),
        requirement: requirement.to_string(),
    }
}

/// The ego's series (id 0) of a trace, labelled `label`; the behaviour is the planner's target
/// lane (the `target_lane` column), `"-"` where a trace has none.
pub fn run_series_from_trace(label: &str, csv: &str) -> Result<RunSeries, PlotError> {
    let mut lines = csv.lines();
    let header = lines.next().unwrap_or_default();
    let cols: Vec<&str> = header.split(',').collect();
    let idx = |name: &str| cols.iter().position(|c| *c == name);
    let (Some(ti), Some(ii), Some(xi), Some(yi), Some(vi)) =
        (idx("t"), idx("id"), idx("x"), idx("y"), idx("speed"))
    else {
        return Err(invalid(
            "trace header".into(),
            header,
            "needs the SPEC §9 columns t,id,x,y,heading,speed,length,width",
        ));
    };
    let lane = idx("target_lane");
    let mut s = RunSeries {
        label: label.to_string(),
        t: Vec::new(),
        x: Vec::new(),
        y: Vec::new(),
        speed: Vec::new(),
        behaviour: Vec::new(),
    };
    for (n, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let get = |i: usize| f.get(i).copied().unwrap_or_default();
        if get(ii) != "0" {
            continue;
        }
        let num = |i: usize, name: &str| {
            get(i)
                .parse::<f64>()
                .map_err(|_| invalid(format!("trace line {} {name}", n + 2), get(i), "a number"))
        };
        s.t.push(num(ti, "t")?);
        s.x.push(num(xi, "x")?);
        s.y.push(num(yi, "y")?);
        s.speed.push(num(vi, "speed")?);
        let b = lane.map(get).filter(|v| !v.is_empty()).unwrap_or("-");
        s.behaviour.push(b.to_string());
    }
    if s.t.is_empty() {
        return Err(invalid(
            "trace".into(),
            "no ego rows",
            "needs rows with id 0",
        ));
    }
    Ok(s)
}

/// One series per solver from the `bench --json` object (`{"rows": [...]}`), in the order
/// the solvers first appear.
pub fn bench_series_from_json(v: &serde_json::Value) -> Result<Vec<BenchSeries>, PlotError> {
    let rows = v["rows"]
        .as_array()
        .ok_or_else(|| invalid("rows".into(), v, "the bench --json object"))?;
    let mut out: Vec<BenchSeries> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let solver = r["solver"]
            .as_str()
            .ok_or_else(|| invalid(format!("rows[{i}].solver"), &r["solver"], "a string"))?;
        let num = |k: &str| {
            r[k].as_f64()
                .ok_or_else(|| invalid(format!("rows[{i}].{k}"), &r[k], "a number"))
        };
        let pos = match out.iter().position(|s| s.solver == solver) {
            Some(p) => p,
            None => {
                out.push(BenchSeries {
                    solver: solver.to_string(),
                    obstacles: Vec::new(),
                    p50_ms: Vec::new(),
                    p95_ms: Vec::new(),
                    p99_ms: Vec::new(),
                    max_ms: Vec::new(),
                });
                out.len() - 1
            }
        };
        let s = &mut out[pos];
        s.obstacles.push(num("obstacles")?);
        s.p50_ms.push(num("p50_ms")?);
        s.p95_ms.push(num("p95_ms")?);
        s.p99_ms.push(num("p99_ms")?);
        s.max_ms.push(num("max_ms")?);
    }
    if out.is_empty() {
        return Err(invalid("rows".into(), "[]", "at least one row"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn traces_and_bench_rows_become_series() {
        let csv = "t,id,x,y,heading,speed,length,width,accel,target_lane,status\n\
                   0,0,1,2,0,25,4.8,1.875,0,0,optimal\n0,7,9,6,0,20,4.8,1.9,0,,\n\
                   0.1,0,3.5,2.1,0,25.1,4.8,1.875,0.1,1,approximate\n";
        let s = run_series_from_trace("IA", csv).unwrap();
        assert_eq!(s.t, vec![0.0, 0.1]);
        assert_eq!(s.behaviour, vec!["0", "1"]);
        assert!(run_series_from_trace("IA", "a,b\n").is_err());
        let v = serde_json::json!({"rows": [
            {"solver": "a", "obstacles": 0, "p50_ms": 1.0, "p95_ms": 2.0, "p99_ms": 3.0, "max_ms": 4.0},
            {"solver": "b", "obstacles": 0, "p50_ms": 1.0, "p95_ms": 2.0, "p99_ms": 3.0, "max_ms": 4.0},
            {"solver": "a", "obstacles": 5, "p50_ms": 1.5, "p95_ms": 2.0, "p99_ms": 3.0, "max_ms": 4.0}]});
        let b = bench_series_from_json(&v).unwrap();
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].obstacles, vec![0.0, 5.0]);
        assert!(bench_series_from_json(&serde_json::json!({"rows": [{"solver": 3}]})).is_err());
    }
}
