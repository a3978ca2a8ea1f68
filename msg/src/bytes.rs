//! A payload as its bytes and back: exactly what lies in shared memory, for recordings that must replay a
//! run bit for bit (JSON loses NaN and, without round-trip formatting, last bits).
//!
//! Every payload is `#[repr(C)]` of `u32`, `u64` and `f64` fields, arrays and nested structs of them, with
//! every padding made an explicit `_pad` field (checked below: each type's size is the sum of its fields'),
//! so a message has no uninitialised byte and every byte string of the right length is a valid message.
//! The bytes are in this machine's byte order; [`NATIVE_ENDIAN`] names it for a reader elsewhere.

use core::mem::size_of;

use crate::header::Payload;

/// Byte order of [`as_bytes`], as recordings name it.
#[cfg(target_endian = "little")]
pub const NATIVE_ENDIAN: &str = "little";
#[cfg(target_endian = "big")]
pub const NATIVE_ENDIAN: &str = "big";

/// The bytes of a message, `size_of::<T>()` of them.
pub fn as_bytes<T: Payload>(message: &T) -> &[u8] {
    // SAFETY: `T: Payload` is repr(C) plain numbers without implicit padding (the tests of this module check
    // every payload type), so all `size_of::<T>()` bytes behind the reference are initialised, and u8 has no
    // alignment requirement. The slice borrows `message`, so it cannot outlive it.
    unsafe { core::slice::from_raw_parts((message as *const T).cast::<u8>(), size_of::<T>()) }
}

/// The message whose bytes are `bytes`, or `None` when `bytes` is not `size_of::<T>()` long.
pub fn from_bytes<T: Payload>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != size_of::<T>() {
        return None;
    }
    let mut message = T::zeroed();
    // SAFETY: the destination is a valid, aligned, writable T of exactly `bytes.len()` bytes that does not
    // overlap `bytes`; every bit pattern of a payload's plain u32/u64/f64 fields is a valid value (the
    // Payload contract), so the copied bytes form a valid T whatever they are.
    unsafe {
        core::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut message as *mut T).cast::<u8>(), bytes.len());
    }
    Some(message)
}

#[cfg(test)]
mod tests {
    use core::mem::size_of;

    use model::polytope::MAX_POLYTOPE_ROWS;
    use model::road::{MAX_ROAD_SEGMENTS, RoadSegment};
    use model::{
        Candidate, CheckCounts, InputPolytope, MAX_HORIZON, MAX_OBSTACLES, Obstacle, Road, Scene, Trajectory,
    };

    use super::*;
    use crate::{
        MAX_BATCHES_PER_TICK, MsgHeader, PlanMsg, PlantStateMsg, SceneMsg, TelemetryMsg, WarmStartMsg,
    };

    const U32: usize = size_of::<u32>();
    const U64: usize = size_of::<u64>();
    const F64: usize = size_of::<f64>();

    /// No implicit padding anywhere: each type's size is the sum of its fields' sizes (the explicit `_pad`
    /// fields counted as the u32 they are). A new field makes the sum wrong and this test names the type.
    #[test]
    fn payloads_have_no_implicit_padding() {
        let header = 3 * U64 + 2 * U32;
        let trajectory = 2 * U32 + (MAX_HORIZON + 1) * 6 * F64 + MAX_HORIZON * 2 * F64;
        let segment = 5 * F64;
        let road = 2 * F64 + 2 * U32 + MAX_ROAD_SEGMENTS * segment;
        let obstacle = 3 * F64;
        let scene = 2 * F64 + road + 2 * U32 + MAX_OBSTACLES * obstacle;
        let rows = MAX_POLYTOPE_ROWS;
        let polytope = 3 * F64 + 2 * U32 + rows * 2 * F64 + rows * F64;
        let candidate = 2 * U32 + 3 * F64 + trajectory;
        let counts = 8 * U32;
        let cases = [
            ("MsgHeader", size_of::<MsgHeader>(), header),
            ("Trajectory", size_of::<Trajectory>(), trajectory),
            ("RoadSegment", size_of::<RoadSegment>(), segment),
            ("Road", size_of::<Road>(), road),
            ("Obstacle", size_of::<Obstacle>(), obstacle),
            ("Scene", size_of::<Scene>(), scene),
            ("InputPolytope", size_of::<InputPolytope>(), polytope),
            ("Candidate", size_of::<Candidate>(), candidate),
            ("CheckCounts", size_of::<CheckCounts>(), counts),
            (
                "PlantStateMsg",
                size_of::<PlantStateMsg>(),
                header + F64 + 6 * F64 + 2 * F64 + 4 * F64 + 5 * F64 + U64 + 2 * U32,
            ),
            ("SceneMsg", size_of::<SceneMsg>(), header + scene + polytope),
            (
                "WarmStartMsg",
                size_of::<WarmStartMsg>(),
                header + candidate + F64 + 2 * U32 + F64 + counts,
            ),
            (
                "PlanMsg",
                size_of::<PlanMsg>(),
                header + 2 * F64 + F64 + trajectory + 4 * U32 + 3 * F64 + F64,
            ),
            (
                "TelemetryMsg",
                size_of::<TelemetryMsg>(),
                header + 2 * U32 + 6 * U64 + MAX_BATCHES_PER_TICK * U64 + U64 + 2 * U32,
            ),
        ];
        for (name, size, fields) in cases {
            assert_eq!(
                size, fields,
                "{name}: {size} B for {fields} B of fields: implicit padding"
            );
        }
    }

    #[test]
    fn bytes_round_trip_every_bit() {
        let mut plan = PlanMsg::zeroed();
        plan.header.tick = 7;
        plan.header.flags = crate::FLAG_RUN_OVER;
        plan.input = [f64::NAN, -0.0];
        plan.mu = f64::from_bits(0x3FE1_9999_9999_999B);
        plan.trajectory.len = 3;
        plan.trajectory.states[2][4] = f64::MIN_POSITIVE / 3.0; // subnormal
        plan.cost = f64::INFINITY;
        let bytes = as_bytes(&plan).to_vec();
        assert_eq!(bytes.len(), size_of::<PlanMsg>());
        let back: PlanMsg = from_bytes(&bytes).unwrap();
        assert_eq!(as_bytes(&back), &bytes[..]);
        assert!(back.input[0].is_nan() && back.input[1].is_sign_negative());
        assert_eq!(back.mu.to_bits(), plan.mu.to_bits());
        assert_eq!(back.trajectory.states[2][4], plan.trajectory.states[2][4]);
        assert_eq!(back.header.tick, 7);
    }

    #[test]
    fn a_byte_string_of_another_length_is_no_message() {
        let state = PlantStateMsg::zeroed();
        let bytes = as_bytes(&state);
        assert!(from_bytes::<PlantStateMsg>(&bytes[1..]).is_none());
        assert!(from_bytes::<SceneMsg>(bytes).is_none());
        let mut longer = bytes.to_vec();
        longer.push(0);
        assert!(from_bytes::<PlantStateMsg>(&longer).is_none());
    }
}
