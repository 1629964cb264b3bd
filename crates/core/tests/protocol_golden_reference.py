"""Independent reference encoder for the golden frames in protocol_frames.rs.

postcard written out by hand (varints, f32/f64 little endian, enum variant indices), zlib's
CRC-32 and a plain COBS encoder: nothing from the Rust crate. Run `python3 FILE` and compare
the printed hex with the test's pinned strings. H is SCHEMA_HASH (pinned in the test too).
"""
import struct, zlib
H = 0xeebababafd793193
VERSION = 8
def v(n):
    out = bytearray()
    while True:
        b = n & 0x7f; n >>= 7
        if n: out.append(b | 0x80)
        else: out.append(b); return bytes(out)
f32 = lambda x: struct.pack('<f', x)
f64 = lambda x: struct.pack('<d', x)
def cobs(data):
    out = bytearray(); block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block)+1); out += block; block = bytearray()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255); out += block; block = bytearray()
    out.append(len(block)+1); out += block
    return bytes(out)
def frame(seq, payload):
    raw = struct.pack('<H', seq) + payload
    raw += struct.pack('<I', zlib.crc32(raw))
    return cobs(raw) + b'\x00'
r = 1.2e-3
def tendons(xs): return v(len(xs)) + b''.join(f64(x) for x in xs)
import math
DX = [r * math.cos(2 * math.pi * i / 4) for i in range(4)]
DY = [r * math.sin(2 * math.pi * i / 4) for i in range(4)]
PI_AP = (f64(0.01) + f64(0.3) + b''.join(f64(x) for x in [0.05, 0.1, 0, 0, 0, 0])
         + b''.join(f64(x) for x in [0.4, 0.3, 0, 0, 0, 0]) + b'\x02' + f64(0.02))
CAL = (f64(0.060) + f64(2e-4) + f64(2e-4) + tendons(DX) + tendons(DY) + tendons([1.0] * 4)
       + tendons([6.3e3] * 4) + f64(0.5) + f64(30.0) + f64(3.0) + f64(0.080) + f64(10.0)
       + f64(math.radians(160.0))
       + b'\x01' + f32(0.1) + f32(0.05) + b'\x01' + PI_AP   # AP: backlash, model
       + b'\x00' + b'\x00'                               # AP: no envelope, generalized play
       + b'\x01' + f32(0.03) + f32(0.01)                 # AP: droop q, b
       + b'\x00' * 5)                                     # RL: nothing measured
host = [
 (0, b'\x00' + v(VERSION) + v(H) + v(0x12345678)),
 (1, b'\x01'),
 (2, b'\x03' + v(2) + v(1000) + f32(0.1) + f32(-0.2) + v(1010) + f32(0.15) + f32(-0.25)),
 (3, b'\x07'),
 (4, b'\x09' + b'\x01' + f64(0.35) + f64(0.01) + f64(0.0) + v(10) + v(100) + b'\x01' + b'\x01' * 4),
 (5, b'\x05'),
 # Configure with the fitted compensator (variant 2), then the measured one (3); every
 # telemetry field selected (four bools at the end).
 (6, b'\x09' + b'\x02' + v(1) + v(100) + b'\x00' + b'\x01' * 4),
 (7, b'\x09' + b'\x03' + f64(0.01) + f64(0.05) + v(1) + v(100) + b'\x00' + b'\x01' * 4),
 # LoadCalibration (variant 8) of the default catheter with AP hysteresis measured.
 (8, b'\x08' + CAL + v(zlib.crc32(CAL))),
 # Release (variant 11).
 (9, b'\x0b'),
]
board = [
 (0, b'\x00' + v(VERSION) + v(H) + v(0x12345678) + b'\x04' + v(1000)),
 (1, b'\x01' + v(1)),
 (2, b'\x02' + v(2) + b'\x07'),
 (3, b'\x05' + v(1234) + b'\x00' + b'\x01' + b'\x02'),
 (4, b'\x05' + v(1300) + b'\x01' + b'\x01' + b'\x02'),
 (5, b'\x03' + b'\x06' + v(5000)
   + v(4) + b''.join(f32(x) for x in [0.001, -0.002, 0.0, 0.0005])
   + v(4) + b''.join(f32(x) for x in [1.0, 2.0, 3.0, 4.0])
   + v(4) + b''.join(f32(x) for x in [3.0, 6.0, 9.0, 12.0])
   + v(3) + v(10) + v(1) + v(2) + v(3) + v(4) + v(5) + b'\x00'
   # catheter attached, id Some(2)
   + b'\x01' + b'\x01' + v(2)
   # pacing: 7 late ticks, worst lag 12345 us
   + v(7) + v(12345)),
 # StateChanged releasing (10) -> released (11).
 (6, b'\x05' + v(77) + b'\x00' + b'\x0a' + b'\x0b'),
]
for name, msgs in [('HOST', host), ('BOARD', board)]:
    print(name)
    for s, p in msgs:
        print('   ', frame(s, p).hex())
