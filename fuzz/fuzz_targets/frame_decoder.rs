//! Fuzzes the frame decoder and the board's receiver with arbitrary byte streams.
//!
//! Checks, beyond "never panics": every byte is consumed, at most one result per sync byte,
//! the counters add up, and every accepted message re-encodes to a frame that decodes to the
//! same bytes again (so nothing accepted is lost or altered by a round trip).
#![no_main]

use libfuzzer_sys::fuzz_target;
use zeroslack_core::protocol::reliable::Received;
use zeroslack_core::protocol::{
    BoardMsg, FrameDecoder, HostMsg, MAX_FRAME, ReliableReceiver, encode_frame,
};

fn reencodes<M>(seq: u16, msg: &M)
where
    M: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut a = [0u8; MAX_FRAME];
    let first = encode_frame(seq, msg, &mut a).expect("a decoded message fits a frame");
    let mut d = FrameDecoder::new();
    let mut again = None;
    for &b in first {
        if let Some(r) = d.push_msg::<M>(b) {
            assert!(again.is_none(), "one frame in, one frame out");
            again = Some(r.expect("a re-encoded frame decodes"));
        }
    }
    let (seq2, msg2) = again.expect("the re-encoded frame ends with a sync byte");
    assert_eq!(seq2, seq);
    let mut b = [0u8; MAX_FRAME];
    let second = encode_frame(seq2, &msg2, &mut b).expect("fits");
    assert_eq!(first, second);
}

fn check<M>(
    data: &[u8],
    mut each: impl FnMut(&Result<(u16, M), zeroslack_core::protocol::FrameError>),
) where
    M: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut d = FrameDecoder::new();
    let mut n = 0u32;
    let mut feed = d.feed::<M>(data);
    for r in feed.by_ref() {
        n += 1;
        if let Ok((seq, msg)) = &r {
            reencodes(*seq, msg);
        }
        each(&r);
    }
    assert_eq!(feed.remaining(), 0);
    let s = *d.stats();
    assert_eq!(s.bytes, data.len() as u64);
    assert!(n as usize <= data.iter().filter(|b| **b == 0).count());
    assert_eq!(n, s.frames_ok + s.bad_total() - s.malformed);
}

fuzz_target!(|data: &[u8]| {
    let mut receiver = ReliableReceiver::new();
    check::<HostMsg>(data, |r| {
        let expected = receiver.expected();
        if let Received::Apply { seq, msg } = receiver.on_frame(r.clone()) {
            if !matches!(msg, HostMsg::Hello { .. }) {
                // Only the next frame of the open session is ever applied.
                assert_eq!(Some(seq), expected);
            }
            let _ = receiver.complete(seq, Ok(()));
        }
    });
    check::<BoardMsg>(data, |_| {});
});
