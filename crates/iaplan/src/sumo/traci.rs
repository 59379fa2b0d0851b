//! A small TraCI client (SUMO's TCP control protocol), with the commands the co-simulation
//! needs: version, execution order, simulation step, vehicle context subscriptions, vehicle
//! getters and setters (speed, modes, `moveToXY`, add), route add, lane shapes and the
//! simulation's collision list.
//!
//! Wire format (big-endian throughout): a *message* is a 4-byte total length (itself
//! included) followed by commands. A *command* is a length byte (itself included) and a
//! command id, then its content; a command longer than 255 bytes has a 0 length byte followed by
//! a 4-byte length (the 1 + 4 bytes included). Every command is answered by a status command
//! (same id, a result byte — 0x00 ok, 0x01 not implemented, 0xff error — and a description
//! string), followed, for getters and subscriptions, by a response command. Values carry a
//! type byte (0x07 ubyte, 0x08 byte, 0x09 int, 0x0b double, 0x0c string, 0x0e string list,
//! 0x0f compound, 0x01 2-D position, …); strings are a 4-byte length and UTF-8 bytes.
//!
//! Every read on the socket has a timeout, so a SUMO that stops answering is an error, never
//! a hang.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

/// Command: get the API version.
pub const CMD_GETVERSION: u8 = 0x00;
/// Command: advance the simulation.
pub const CMD_SIMSTEP: u8 = 0x02;
/// Command: set this client's execution order.
pub const CMD_SETORDER: u8 = 0x03;
/// Command: close the connection (SUMO ends).
pub const CMD_CLOSE: u8 = 0x7f;
/// Command: get a lane variable.
pub const CMD_GET_LANE_VARIABLE: u8 = 0xa3;
/// Command: get a vehicle variable.
pub const CMD_GET_VEHICLE_VARIABLE: u8 = 0xa4;
/// Command: set a vehicle variable.
pub const CMD_SET_VEHICLE_VARIABLE: u8 = 0xc4;
/// Command: set a route variable (add a route).
pub const CMD_SET_ROUTE_VARIABLE: u8 = 0xc6;
/// Command: get a simulation variable.
pub const CMD_GET_SIM_VARIABLE: u8 = 0xab;
/// Command: subscribe to the vehicles around a vehicle.
pub const CMD_SUBSCRIBE_VEHICLE_CONTEXT: u8 = 0x84;
/// Response: a vehicle context subscription's values.
pub const RESPONSE_SUBSCRIBE_VEHICLE_CONTEXT: u8 = 0x94;

/// Variable: speed \[m/s\].
pub const VAR_SPEED: u8 = 0x40;
/// Variable: position (front bumper centre) \[m\].
pub const VAR_POSITION: u8 = 0x42;
/// Variable: angle \[deg\], clockwise from north.
pub const VAR_ANGLE: u8 = 0x43;
/// Variable: length \[m\].
pub const VAR_LENGTH: u8 = 0x44;
/// Variable: width \[m\].
pub const VAR_WIDTH: u8 = 0x4d;
/// Variable: vehicle type id.
pub const VAR_TYPE: u8 = 0x4f;
/// Variable: shape (lanes).
pub const VAR_SHAPE: u8 = 0x4e;
/// Variable: edge id.
pub const VAR_ROAD_ID: u8 = 0x50;
/// Variable: lane id.
pub const VAR_LANE_ID: u8 = 0x51;
/// Variable: lane index.
pub const VAR_LANE_INDEX: u8 = 0x52;
/// A vehicle's position along its lane \[m\] (get).
pub const VAR_LANEPOSITION: u8 = 0x56;
/// Move a vehicle to a lane and a position along it (set; compound: lane, position, reason).
pub const VAR_MOVE_TO: u8 = 0x5c;
/// A vehicle's lateral offset from its lane's centre \[m\] (set; positive to the left).
pub const VAR_LANEPOSITION_LAT: u8 = 0xb8;
/// Variable: leader and gap (parameter: look-ahead distance).
pub const VAR_LEADER: u8 = 0x68;
/// Variable: acceleration \[m/s²\].
pub const VAR_ACCELERATION: u8 = 0x72;
/// Variable: simulation time \[s\].
pub const VAR_TIME: u8 = 0x66;
/// Variable: vehicles still expected (running or waiting).
pub const VAR_MIN_EXPECTED_VEHICLES: u8 = 0x7d;
/// Variable: the collisions of the last step.
pub const VAR_COLLISIONS: u8 = 0x23;
/// Variable: the speed mode bit set.
pub const VAR_SPEEDSETMODE: u8 = 0xb3;
/// Variable: move to x, y (with edge, lane, angle, keepRoute and match radius).
pub const MOVE_TO_XY: u8 = 0xb4;
/// Variable: the lane change mode bit set.
pub const VAR_LANECHANGE_MODE: u8 = 0xb6;
/// Variable: add (route).
pub const ADD: u8 = 0x80;
/// Variable: remove (vehicle).
pub const REMOVE: u8 = 0x81;
/// Variable: add a vehicle with all its departure attributes.
pub const ADD_FULL: u8 = 0x85;
/// Variable: the vehicle's maximum speed \[m/s\].
pub const VAR_MAXSPEED: u8 = 0x41;

/// Type: 2-D position.
pub const POSITION_2D: u8 = 0x01;
/// Type: 3-D position.
pub const POSITION_3D: u8 = 0x03;
/// Type: polygon.
pub const TYPE_POLYGON: u8 = 0x06;
/// Type: unsigned byte.
pub const TYPE_UBYTE: u8 = 0x07;
/// Type: signed byte.
pub const TYPE_BYTE: u8 = 0x08;
/// Type: 32-bit integer.
pub const TYPE_INTEGER: u8 = 0x09;
/// Type: double.
pub const TYPE_DOUBLE: u8 = 0x0b;
/// Type: string.
pub const TYPE_STRING: u8 = 0x0c;
/// Type: list of strings.
pub const TYPE_STRINGLIST: u8 = 0x0e;
/// Type: compound.
pub const TYPE_COMPOUND: u8 = 0x0f;
/// Type: list of doubles.
pub const TYPE_DOUBLELIST: u8 = 0x10;
/// Type: colour.
pub const TYPE_COLOR: u8 = 0x11;
/// SUMO's "no value" double (e.g. an angle left to the road).
pub const INVALID_DOUBLE: f64 = -1_073_741_824.0;

/// Why a TraCI exchange failed.
#[derive(Debug, thiserror::Error)]
pub enum TraciError {
    /// The socket failed.
    #[error("TraCI connection: {0}")]
    Io(#[from] std::io::Error),
    /// SUMO did not answer within the read timeout.
    #[error("SUMO did not answer within {0:?} (TraCI read timeout)")]
    Timeout(Duration),
    /// SUMO closed the connection.
    #[error("SUMO closed the TraCI connection")]
    Closed,
    /// The bytes are not TraCI.
    #[error("TraCI protocol: {0}")]
    Protocol(String),
    /// SUMO refused a command.
    #[error("SUMO refused command 0x{command:02x}: {message}")]
    Refused {
        /// The command id.
        command: u8,
        /// SUMO's description.
        message: String,
    },
}

/// A value as TraCI types it.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Unsigned byte.
    UByte(u8),
    /// Signed byte.
    Byte(i8),
    /// Integer.
    Int(i32),
    /// Double.
    Double(f64),
    /// String.
    Str(String),
    /// String list.
    StrList(Vec<String>),
    /// Compound of typed values.
    Compound(Vec<Value>),
    /// 2-D position.
    Pos2(f64, f64),
    /// 3-D position.
    Pos3(f64, f64, f64),
    /// Polygon (list of points).
    Polygon(Vec<(f64, f64)>),
    /// Double list.
    DoubleList(Vec<f64>),
    /// Colour (r, g, b, a).
    Color([u8; 4]),
}

impl Value {
    /// The value as a double (integers widen).
    pub fn as_f64(&self) -> Result<f64, TraciError> {
        match self {
            Value::Double(v) => Ok(*v),
            Value::Int(v) => Ok(f64::from(*v)),
            other => Err(TraciError::Protocol(format!(
                "expected a double, got {other:?}"
            ))),
        }
    }

    /// The value as an integer.
    pub fn as_i32(&self) -> Result<i32, TraciError> {
        match self {
            Value::Int(v) => Ok(*v),
            Value::UByte(v) => Ok(i32::from(*v)),
            Value::Byte(v) => Ok(i32::from(*v)),
            other => Err(TraciError::Protocol(format!(
                "expected an integer, got {other:?}"
            ))),
        }
    }

    /// The value as a string.
    pub fn as_str(&self) -> Result<&str, TraciError> {
        match self {
            Value::Str(s) => Ok(s),
            other => Err(TraciError::Protocol(format!(
                "expected a string, got {other:?}"
            ))),
        }
    }

    /// The value as a 2-D position (a 3-D one drops z).
    pub fn as_pos(&self) -> Result<(f64, f64), TraciError> {
        match self {
            Value::Pos2(x, y) | Value::Pos3(x, y, _) => Ok((*x, *y)),
            other => Err(TraciError::Protocol(format!(
                "expected a position, got {other:?}"
            ))),
        }
    }
}

/// Builds the content of one command.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Writer {
    /// The bytes so far.
    pub buf: Vec<u8>,
}

impl Writer {
    /// An empty writer.
    pub fn new() -> Self {
        Self::default()
    }
    /// A raw unsigned byte.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }
    /// A raw integer.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.buf.extend_from_slice(&v.to_be_bytes());
        self
    }
    /// A raw double.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.buf.extend_from_slice(&v.to_be_bytes());
        self
    }
    /// A raw string (length and bytes).
    pub fn string(&mut self, s: &str) -> &mut Self {
        let len = i32::try_from(s.len()).expect("string shorter than 2 GiB");
        self.i32(len);
        self.buf.extend_from_slice(s.as_bytes());
        self
    }
    /// A typed integer.
    pub fn typed_i32(&mut self, v: i32) -> &mut Self {
        self.u8(TYPE_INTEGER).i32(v)
    }
    /// A typed double.
    pub fn typed_f64(&mut self, v: f64) -> &mut Self {
        self.u8(TYPE_DOUBLE).f64(v)
    }
    /// A typed string.
    pub fn typed_string(&mut self, s: &str) -> &mut Self {
        self.u8(TYPE_STRING).string(s)
    }
    /// A typed signed byte.
    pub fn typed_byte(&mut self, v: i8) -> &mut Self {
        self.u8(TYPE_BYTE).u8(v.to_be_bytes()[0])
    }
    /// A typed string list.
    pub fn typed_string_list(&mut self, items: &[&str]) -> &mut Self {
        let n = i32::try_from(items.len()).expect("fewer than 2^31 items");
        self.u8(TYPE_STRINGLIST).i32(n);
        for s in items {
            self.string(s);
        }
        self
    }
    /// The header of a typed compound of `n` items.
    pub fn compound(&mut self, n: i32) -> &mut Self {
        self.u8(TYPE_COMPOUND).i32(n)
    }
}

/// One command: its id and content.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// Command id.
    pub id: u8,
    /// Content after the id.
    pub content: Vec<u8>,
}

impl Command {
    /// Appends the command's bytes (short or extended length form) to `out`.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let short = 1 + 1 + self.content.len();
        if short <= 255 {
            out.push(short as u8);
        } else {
            out.push(0);
            let long = i32::try_from(short + 4).expect("command shorter than 2 GiB");
            out.extend_from_slice(&long.to_be_bytes());
        }
        out.push(self.id);
        out.extend_from_slice(&self.content);
    }
}

/// A whole message: the 4-byte total length and the commands.
pub fn encode_message(cmds: &[Command]) -> Vec<u8> {
    let mut out = vec![0; 4];
    for c in cmds {
        c.encode_into(&mut out);
    }
    let len = u32::try_from(out.len()).expect("message shorter than 4 GiB");
    out[..4].copy_from_slice(&len.to_be_bytes());
    out
}

/// Reads values from a received message.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }
    /// Bytes left.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }
    /// Current position.
    pub fn position(&self) -> usize {
        self.pos
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], TraciError> {
        if self.remaining() < n {
            return Err(TraciError::Protocol(format!(
                "message ends early: {n} bytes wanted at offset {}, {} left",
                self.pos,
                self.remaining()
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    /// A raw unsigned byte.
    pub fn u8(&mut self) -> Result<u8, TraciError> {
        Ok(self.take(1)?[0])
    }
    /// A raw integer.
    pub fn i32(&mut self) -> Result<i32, TraciError> {
        let b = self.take(4)?;
        Ok(i32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    }
    /// A raw double.
    pub fn f64(&mut self) -> Result<f64, TraciError> {
        let b = self.take(8)?;
        let mut a = [0; 8];
        a.copy_from_slice(b);
        Ok(f64::from_be_bytes(a))
    }
    fn count(&mut self) -> Result<usize, TraciError> {
        let n = self.i32()?;
        usize::try_from(n).map_err(|_| TraciError::Protocol(format!("negative length {n}")))
    }
    /// A raw string.
    pub fn string(&mut self) -> Result<String, TraciError> {
        let n = self.count()?;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec())
            .map_err(|e| TraciError::Protocol(format!("string is not UTF-8: {e}")))
    }
    /// A typed value.
    pub fn value(&mut self) -> Result<Value, TraciError> {
        let ty = self.u8()?;
        Ok(match ty {
            TYPE_UBYTE => Value::UByte(self.u8()?),
            TYPE_BYTE => Value::Byte(i8::from_be_bytes([self.u8()?])),
            TYPE_INTEGER => Value::Int(self.i32()?),
            TYPE_DOUBLE => Value::Double(self.f64()?),
            TYPE_STRING => Value::Str(self.string()?),
            TYPE_STRINGLIST => {
                let n = self.count()?;
                let mut v = Vec::with_capacity(n.min(4096));
                for _ in 0..n {
                    v.push(self.string()?);
                }
                Value::StrList(v)
            }
            TYPE_COMPOUND => {
                let n = self.count()?;
                let mut v = Vec::with_capacity(n.min(4096));
                for _ in 0..n {
                    v.push(self.value()?);
                }
                Value::Compound(v)
            }
            POSITION_2D => Value::Pos2(self.f64()?, self.f64()?),
            POSITION_3D => Value::Pos3(self.f64()?, self.f64()?, self.f64()?),
            TYPE_POLYGON => {
                let mut n = usize::from(self.u8()?);
                if n == 0 {
                    n = self.count()?;
                }
                let mut v = Vec::with_capacity(n.min(4096));
                for _ in 0..n {
                    v.push((self.f64()?, self.f64()?));
                }
                Value::Polygon(v)
            }
            TYPE_DOUBLELIST => {
                let n = self.count()?;
                let mut v = Vec::with_capacity(n.min(4096));
                for _ in 0..n {
                    v.push(self.f64()?);
                }
                Value::DoubleList(v)
            }
            TYPE_COLOR => {
                let b = self.take(4)?;
                Value::Color([b[0], b[1], b[2], b[3]])
            }
            other => {
                return Err(TraciError::Protocol(format!(
                    "unknown value type 0x{other:02x} at offset {}",
                    self.pos - 1
                )))
            }
        })
    }
    /// The header of one command: (id, content length after the id).
    pub fn command_header(&mut self) -> Result<(u8, usize), TraciError> {
        let short = usize::from(self.u8()?);
        let (len, header) = if short == 0 {
            (self.count()?, 5)
        } else {
            (short, 1)
        };
        if len < header + 1 {
            return Err(TraciError::Protocol(format!(
                "command length {len} too short"
            )));
        }
        let id = self.u8()?;
        Ok((id, len - header - 1))
    }
    /// One status command answering command `expect`: Ok, or SUMO's refusal.
    pub fn status(&mut self, expect: u8) -> Result<(), TraciError> {
        let (id, _) = self.command_header()?;
        if id != expect {
            return Err(TraciError::Protocol(format!(
                "status for command 0x{id:02x}, expected 0x{expect:02x}"
            )));
        }
        let result = self.u8()?;
        let message = self.string()?;
        match result {
            0x00 => Ok(()),
            0x01 => Err(TraciError::Refused {
                command: id,
                message: format!("not implemented: {message}"),
            }),
            _ => Err(TraciError::Refused {
                command: id,
                message,
            }),
        }
    }
}

/// One vehicle's values in a context subscription.
#[derive(Debug, Clone, PartialEq)]
pub struct ContextObject {
    /// Vehicle id.
    pub id: String,
    /// (variable id, value) in the order subscribed.
    pub values: Vec<(u8, Value)>,
}

impl ContextObject {
    /// The value of variable `var`.
    pub fn get(&self, var: u8) -> Result<&Value, TraciError> {
        self.values
            .iter()
            .find(|(v, _)| *v == var)
            .map(|(_, x)| x)
            .ok_or_else(|| {
                TraciError::Protocol(format!("variable 0x{var:02x} missing for {}", self.id))
            })
    }
}

/// A context subscription's result.
#[derive(Debug, Clone, PartialEq)]
pub struct ContextResult {
    /// The vehicle the context is around.
    pub ego: String,
    /// The vehicles in range (the ego included).
    pub objects: Vec<ContextObject>,
}

/// Reads one subscription response command (context form).
pub fn read_context(r: &mut Reader<'_>) -> Result<ContextResult, TraciError> {
    let (id, len) = r.command_header()?;
    let start = r.position();
    if id != RESPONSE_SUBSCRIBE_VEHICLE_CONTEXT {
        return Err(TraciError::Protocol(format!(
            "subscription response 0x{id:02x} is not a vehicle context"
        )));
    }
    let ego = r.string()?;
    let _domain = r.u8()?;
    let nvars = usize::from(r.u8()?);
    let nobj = r.count()?;
    let mut objects = Vec::with_capacity(nobj);
    for _ in 0..nobj {
        let oid = r.string()?;
        let mut values = Vec::with_capacity(nvars);
        for _ in 0..nvars {
            let var = r.u8()?;
            let status = r.u8()?;
            let v = r.value()?;
            if status != 0 {
                return Err(TraciError::Protocol(format!(
                    "subscribed variable 0x{var:02x} of {oid} failed: {v:?}"
                )));
            }
            values.push((var, v));
        }
        objects.push(ContextObject { id: oid, values });
    }
    if r.position() - start != len {
        return Err(TraciError::Protocol(format!(
            "context response of {len} bytes, read {}",
            r.position() - start
        )));
    }
    Ok(ContextResult { ego, objects })
}

/// One collision from SUMO's list.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// The vehicle that collided (the one behind).
    pub collider: String,
    /// The vehicle it collided with.
    pub victim: String,
    /// SUMO's collision type (`collision`, `frontal`, `side`, …).
    pub kind: String,
    /// The lane.
    pub lane: String,
}

/// Reads the collision list (a compound: its item count, an integer `n`, then `n` times
/// collider, victim, their types, their speeds, the collision type, the lane and the position,
/// each typed).
pub fn read_collisions(r: &mut Reader<'_>) -> Result<Vec<Collision>, TraciError> {
    let ty = r.u8()?;
    if ty != TYPE_COMPOUND {
        return Err(TraciError::Protocol(format!(
            "collisions: type 0x{ty:02x}, expected a compound"
        )));
    }
    let _items = r.i32()?;
    let n = r.value()?.as_i32()?;
    let n = usize::try_from(n).map_err(|_| TraciError::Protocol("collisions: negative".into()))?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let mut v = Vec::with_capacity(9);
        for _ in 0..9 {
            v.push(r.value()?);
        }
        out.push(Collision {
            collider: v[0].as_str()?.to_owned(),
            victim: v[1].as_str()?.to_owned(),
            kind: v[6].as_str()?.to_owned(),
            lane: v[7].as_str()?.to_owned(),
        });
    }
    Ok(out)
}

/// A vehicle getter command.
pub fn get_vehicle(var: u8, id: &str) -> Command {
    let mut w = Writer::new();
    w.u8(var).string(id);
    Command {
        id: CMD_GET_VEHICLE_VARIABLE,
        content: w.buf,
    }
}

/// The arguments of `moveToXY`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveToXy<'a> {
    /// Edge hint ("" for none).
    pub edge: &'a str,
    /// Lane index hint (-1 for none).
    pub lane: i32,
    /// Front bumper centre x \[m\].
    pub x: f64,
    /// Front bumper centre y \[m\].
    pub y: f64,
    /// Angle \[deg\], clockwise from north ([`INVALID_DOUBLE`]: the road's).
    pub angle: f64,
    /// 0: any edge, 1: on the route, 2: anywhere (even off the network).
    pub keep_route: i8,
    /// Largest distance to a matching lane \[m\].
    pub match_threshold: f64,
}

/// The `moveToXY` command.
pub fn move_to_xy(id: &str, m: &MoveToXy<'_>) -> Command {
    let mut w = Writer::new();
    w.u8(MOVE_TO_XY).string(id).compound(7);
    w.typed_string(m.edge)
        .typed_i32(m.lane)
        .typed_f64(m.x)
        .typed_f64(m.y)
        .typed_f64(m.angle)
        .typed_byte(m.keep_route)
        .typed_f64(m.match_threshold);
    Command {
        id: CMD_SET_VEHICLE_VARIABLE,
        content: w.buf,
    }
}

/// A vehicle setter with a typed double (speed, max speed).
pub fn set_vehicle_f64(var: u8, id: &str, v: f64) -> Command {
    let mut w = Writer::new();
    w.u8(var).string(id).typed_f64(v);
    Command {
        id: CMD_SET_VEHICLE_VARIABLE,
        content: w.buf,
    }
}

/// A vehicle setter with a typed integer (speed mode, lane change mode).
pub fn set_vehicle_i32(var: u8, id: &str, v: i32) -> Command {
    let mut w = Writer::new();
    w.u8(var).string(id).typed_i32(v);
    Command {
        id: CMD_SET_VEHICLE_VARIABLE,
        content: w.buf,
    }
}

/// Where and how a vehicle departs (`vehicle.add`).
#[derive(Debug, Clone, PartialEq)]
pub struct Departure<'a> {
    /// Route id.
    pub route: &'a str,
    /// Vehicle type id.
    pub vtype: &'a str,
    /// Depart time ("now" or seconds).
    pub depart: &'a str,
    /// Depart lane ("best", "free", an index).
    pub lane: &'a str,
    /// Depart position ("base", metres).
    pub pos: &'a str,
    /// Depart speed ("max", "desired", m/s).
    pub speed: &'a str,
}

/// The `vehicle.add` command (ADD_FULL with the departure attributes, defaults elsewhere).
pub fn add_vehicle(id: &str, d: &Departure<'_>) -> Command {
    let mut w = Writer::new();
    w.u8(ADD_FULL).string(id).compound(14);
    for s in [
        d.route, d.vtype, d.depart, d.lane, d.pos, d.speed, "current", "max", "current", "", "",
        "", // arrival lane, position, speed; from/to TAZ; line
    ] {
        w.typed_string(s);
    }
    w.typed_i32(0).typed_i32(0); // person capacity and number
    Command {
        id: CMD_SET_VEHICLE_VARIABLE,
        content: w.buf,
    }
}

/// The `route.add` command.
pub fn add_route(id: &str, edges: &[&str]) -> Command {
    let mut w = Writer::new();
    w.u8(ADD).string(id).typed_string_list(edges);
    Command {
        id: CMD_SET_ROUTE_VARIABLE,
        content: w.buf,
    }
}

/// A vehicle context subscription: the `vars` of every vehicle within `range` of `ego`.
pub fn subscribe_vehicle_context(ego: &str, range: f64, vars: &[u8]) -> Command {
    let mut w = Writer::new();
    w.f64(0.0).f64(1e9).string(ego); // begin, end (all the run)
    w.u8(CMD_GET_VEHICLE_VARIABLE).f64(range);
    w.u8(u8::try_from(vars.len()).expect("fewer than 256 variables"));
    for v in vars {
        w.u8(*v);
    }
    Command {
        id: CMD_SUBSCRIBE_VEHICLE_CONTEXT,
        content: w.buf,
    }
}

/// A TraCI connection (blocking, every read with a timeout).
#[derive(Debug)]
pub struct Connection {
    stream: TcpStream,
    timeout: Duration,
    /// The context subscription results of the last step.
    pub contexts: Vec<ContextResult>,
}

impl Connection {
    /// Wraps a connected stream; `timeout` bounds every read.
    pub fn new(stream: TcpStream, timeout: Duration) -> Result<Self, TraciError> {
        stream.set_read_timeout(Some(timeout))?;
        stream.set_write_timeout(Some(timeout))?;
        stream.set_nodelay(true)?;
        Ok(Self {
            stream,
            timeout,
            contexts: Vec::new(),
        })
    }

    fn read_exact(&mut self, buf: &mut [u8]) -> Result<(), TraciError> {
        match self.stream.read_exact(buf) {
            Ok(()) => Ok(()),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Err(TraciError::Timeout(self.timeout))
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::UnexpectedEof
                        | std::io::ErrorKind::ConnectionReset
                        | std::io::ErrorKind::ConnectionAborted
                        | std::io::ErrorKind::BrokenPipe
                ) =>
            {
                Err(TraciError::Closed)
            }
            Err(e) => Err(e.into()),
        }
    }

    /// Sends `cmds` as one message and returns the answer's bytes (after the length).
    pub fn exchange(&mut self, cmds: &[Command]) -> Result<Vec<u8>, TraciError> {
        let msg = encode_message(cmds);
        match self.stream.write_all(&msg) {
            Ok(()) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::ConnectionReset
                ) =>
            {
                return Err(TraciError::Closed)
            }
            Err(e) => return Err(e.into()),
        }
        let mut len = [0; 4];
        self.read_exact(&mut len)?;
        let n = u32::from_be_bytes(len) as usize;
        if !(4..=(256 << 20)).contains(&n) {
            return Err(TraciError::Protocol(format!("message length {n}")));
        }
        let mut body = vec![0; n - 4];
        self.read_exact(&mut body)?;
        Ok(body)
    }

    /// Sends commands that answer with a status only; checks every status.
    pub fn set(&mut self, cmds: &[Command]) -> Result<(), TraciError> {
        let body = self.exchange(cmds)?;
        let mut r = Reader::new(&body);
        let mut first_err = None;
        for c in cmds {
            if let Err(e) = r.status(c.id) {
                match e {
                    TraciError::Refused { .. } => {
                        first_err.get_or_insert(e);
                    }
                    other => return Err(other),
                }
            }
        }
        first_err.map_or(Ok(()), Err)
    }

    /// Sends getter commands; returns each one's typed value.
    pub fn get(&mut self, cmds: &[Command]) -> Result<Vec<Value>, TraciError> {
        let body = self.exchange(cmds)?;
        let mut r = Reader::new(&body);
        let mut out = Vec::with_capacity(cmds.len());
        for c in cmds {
            r.status(c.id)?;
            let (_id, _len) = r.command_header()?;
            let _var = r.u8()?;
            let _obj = r.string()?;
            out.push(r.value()?);
        }
        Ok(out)
    }

    /// `getVersion`: (API version, SUMO's identifier).
    pub fn version(&mut self) -> Result<(i32, String), TraciError> {
        let body = self.exchange(&[Command {
            id: CMD_GETVERSION,
            content: Vec::new(),
        }])?;
        let mut r = Reader::new(&body);
        r.status(CMD_GETVERSION)?;
        let (id, _) = r.command_header()?;
        if id != CMD_GETVERSION {
            return Err(TraciError::Protocol(format!("version response 0x{id:02x}")));
        }
        Ok((r.i32()?, r.string()?))
    }

    /// `setOrder`: this client's place among several.
    pub fn set_order(&mut self, order: i32) -> Result<(), TraciError> {
        let mut w = Writer::new();
        w.i32(order);
        self.set(&[Command {
            id: CMD_SETORDER,
            content: w.buf,
        }])
    }

    /// `simulationStep` to `time` (0: one step); keeps the context subscription results.
    pub fn step(&mut self, time: f64) -> Result<(), TraciError> {
        let mut w = Writer::new();
        w.f64(time);
        let body = self.exchange(&[Command {
            id: CMD_SIMSTEP,
            content: w.buf,
        }])?;
        let mut r = Reader::new(&body);
        r.status(CMD_SIMSTEP)?;
        let n = r.count()?;
        self.contexts.clear();
        for _ in 0..n {
            self.contexts.push(read_context(&mut r)?);
        }
        Ok(())
    }

    /// Subscribes to the vehicles around `ego`; returns the current values.
    pub fn subscribe_context(
        &mut self,
        ego: &str,
        range: f64,
        vars: &[u8],
    ) -> Result<ContextResult, TraciError> {
        let body = self.exchange(&[subscribe_vehicle_context(ego, range, vars)])?;
        let mut r = Reader::new(&body);
        r.status(CMD_SUBSCRIBE_VEHICLE_CONTEXT)?;
        read_context(&mut r)
    }

    /// A simulation variable.
    pub fn sim_var(&mut self, var: u8) -> Result<Value, TraciError> {
        let mut w = Writer::new();
        w.u8(var).string("");
        let mut v = self.get(&[Command {
            id: CMD_GET_SIM_VARIABLE,
            content: w.buf,
        }])?;
        Ok(v.remove(0))
    }

    /// The collisions of the last step.
    pub fn collisions(&mut self) -> Result<Vec<Collision>, TraciError> {
        let mut w = Writer::new();
        w.u8(VAR_COLLISIONS).string("");
        let body = self.exchange(&[Command {
            id: CMD_GET_SIM_VARIABLE,
            content: w.buf,
        }])?;
        let mut r = Reader::new(&body);
        r.status(CMD_GET_SIM_VARIABLE)?;
        let _ = r.command_header()?;
        let _var = r.u8()?;
        let _obj = r.string()?;
        read_collisions(&mut r)
    }

    /// A lane's shape.
    pub fn lane_shape(&mut self, lane: &str) -> Result<Vec<(f64, f64)>, TraciError> {
        let mut w = Writer::new();
        w.u8(VAR_SHAPE).string(lane);
        match self
            .get(&[Command {
                id: CMD_GET_LANE_VARIABLE,
                content: w.buf,
            }])?
            .remove(0)
        {
            Value::Polygon(p) => Ok(p),
            other => Err(TraciError::Protocol(format!(
                "lane shape: expected a polygon, got {other:?}"
            ))),
        }
    }

    /// A lane's width \[m\].
    pub fn lane_width(&mut self, lane: &str) -> Result<f64, TraciError> {
        let mut w = Writer::new();
        w.u8(VAR_WIDTH).string(lane);
        self.get(&[Command {
            id: CMD_GET_LANE_VARIABLE,
            content: w.buf,
        }])?
        .remove(0)
        .as_f64()
    }

    /// Closes the connection (SUMO then ends).
    pub fn close(&mut self) -> Result<(), TraciError> {
        self.set(&[Command {
            id: CMD_CLOSE,
            content: Vec::new(),
        }])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_and_long_commands_encode_their_length() {
        let c = Command {
            id: CMD_SIMSTEP,
            content: 1.5f64.to_be_bytes().to_vec(),
        };
        let m = encode_message(std::slice::from_ref(&c));
        // 4 (message length) + 1 (command length) + 1 (id) + 8 (double).
        assert_eq!(m, vec![0, 0, 0, 14, 10, 0x02, 0x3f, 0xf8, 0, 0, 0, 0, 0, 0]);
        let long = Command {
            id: 0xc4,
            content: vec![7; 300],
        };
        let m = encode_message(&[long]);
        assert_eq!(m.len(), 4 + 1 + 4 + 1 + 300);
        assert_eq!(&m[..4], &(310u32).to_be_bytes());
        assert_eq!(m[4], 0);
        assert_eq!(&m[5..9], &(306i32).to_be_bytes());
        assert_eq!(m[9], 0xc4);
        let mut r = Reader::new(&m[4..]);
        assert_eq!(r.command_header().unwrap(), (0xc4, 300));
    }

    #[test]
    fn move_to_xy_bytes() {
        let c = move_to_xy(
            "ego",
            &MoveToXy {
                edge: "",
                lane: -1,
                x: 1.0,
                y: -2.0,
                angle: 90.0,
                keep_route: 2,
                match_threshold: 100.0,
            },
        );
        let mut expect = vec![MOVE_TO_XY, 0, 0, 0, 3, b'e', b'g', b'o', 0x0f, 0, 0, 0, 7];
        expect.extend_from_slice(&[0x0c, 0, 0, 0, 0]);
        expect.extend_from_slice(&[0x09, 0xff, 0xff, 0xff, 0xff]);
        for v in [1.0f64, -2.0, 90.0] {
            expect.push(0x0b);
            expect.extend_from_slice(&v.to_be_bytes());
        }
        expect.extend_from_slice(&[0x08, 2, 0x0b]);
        expect.extend_from_slice(&100.0f64.to_be_bytes());
        assert_eq!(c.id, 0xc4);
        assert_eq!(c.content, expect);
    }

    #[test]
    fn status_ok_and_refusal() {
        // length 1+1+1+4 = 7, id 0x02, result 0, empty description.
        let ok = [7, 0x02, 0, 0, 0, 0, 0];
        Reader::new(&ok).status(0x02).unwrap();
        let err = [9, 0xc4, 0xff, 0, 0, 0, 2, b'n', b'o'];
        match Reader::new(&err).status(0xc4) {
            Err(TraciError::Refused { command, message }) => {
                assert_eq!(command, 0xc4);
                assert_eq!(message, "no");
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            Reader::new(&ok).status(0x03),
            Err(TraciError::Protocol(_))
        ));
        // A message cut short is a protocol error, not a panic.
        assert!(matches!(
            Reader::new(&ok[..5]).status(0x02),
            Err(TraciError::Protocol(_))
        ));
    }

    #[test]
    fn typed_values_round_trip() {
        let mut w = Writer::new();
        w.compound(3).typed_string("a").typed_f64(2.5).typed_i32(-4);
        w.u8(POSITION_2D).f64(1.0).f64(2.0);
        w.typed_string_list(&["x", "yz"]);
        w.u8(TYPE_POLYGON).u8(2).f64(0.0).f64(1.0).f64(2.0).f64(3.0);
        let mut r = Reader::new(&w.buf);
        assert_eq!(
            r.value().unwrap(),
            Value::Compound(vec![
                Value::Str("a".into()),
                Value::Double(2.5),
                Value::Int(-4)
            ])
        );
        assert_eq!(r.value().unwrap(), Value::Pos2(1.0, 2.0));
        assert_eq!(
            r.value().unwrap(),
            Value::StrList(vec!["x".into(), "yz".into()])
        );
        assert_eq!(
            r.value().unwrap(),
            Value::Polygon(vec![(0.0, 1.0), (2.0, 3.0)])
        );
        assert_eq!(r.remaining(), 0);
        assert!(matches!(
            Reader::new(&[0x55]).value(),
            Err(TraciError::Protocol(_))
        ));
    }

    #[test]
    fn context_response_and_collisions_parse() {
        let mut w = Writer::new();
        w.string("ego").u8(0xa4).u8(2).i32(2);
        for (id, x) in [("ego", 10.0), ("c1", 30.0)] {
            w.string(id);
            w.u8(VAR_POSITION).u8(0).u8(POSITION_2D).f64(x).f64(-6.0);
            w.u8(VAR_SPEED).u8(0).typed_f64(25.0);
        }
        let mut buf = Vec::new();
        Command {
            id: RESPONSE_SUBSCRIBE_VEHICLE_CONTEXT,
            content: w.buf,
        }
        .encode_into(&mut buf);
        let c = read_context(&mut Reader::new(&buf)).unwrap();
        assert_eq!(c.ego, "ego");
        assert_eq!(c.objects.len(), 2);
        assert_eq!(c.objects[1].id, "c1");
        assert_eq!(
            c.objects[1].get(VAR_POSITION).unwrap().as_pos().unwrap(),
            (30.0, -6.0)
        );
        assert!(c.objects[1].get(VAR_ANGLE).is_err());

        // The item count of the compound is not 1 + 9n in SUMO 1.28: it is not relied on.
        let mut w = Writer::new();
        w.compound(5).typed_i32(1);
        for s in ["a", "b", "t1", "t2"] {
            w.typed_string(s);
        }
        w.typed_f64(20.0).typed_f64(10.0);
        w.typed_string("collision")
            .typed_string("E_0")
            .typed_f64(55.0);
        let mut r = Reader::new(&w.buf);
        let cs = read_collisions(&mut r).unwrap();
        assert_eq!(r.remaining(), 0);
        assert_eq!(
            cs,
            vec![Collision {
                collider: "a".into(),
                victim: "b".into(),
                kind: "collision".into(),
                lane: "E_0".into()
            }]
        );
        let mut w = Writer::new();
        w.compound(1).typed_i32(0);
        assert!(read_collisions(&mut Reader::new(&w.buf))
            .unwrap()
            .is_empty());
        let mut w = Writer::new();
        w.typed_i32(0);
        assert!(read_collisions(&mut Reader::new(&w.buf)).is_err());
    }
}
