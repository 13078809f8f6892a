#!/usr/bin/env python3
"""Writes the committed seed corpus of the fuzz targets (tests/fuzz/corpus/NAME/).

Usage: tests/fuzz/make_corpus.py TAGTRUTH_BINARY

Each seed is a small valid input of its kind, so the fuzzer starts inside the format:
configurations, PGM/PPM/PNG/JPEG images (JPEG through libturbojpeg, the decoder's own
library), telemetry datagrams and a calibration store written by tagtruth itself,
intrinsics files, detector images, HTTP requests.
"""
import ctypes
import math
import os
import socket
import struct
import subprocess
import sys
import tempfile
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
CORPUS = os.path.join(HERE, "corpus")


def put(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def png_grey(w, h, pixels):
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    raw = b"".join(b"\0" + pixels[y * w:(y + 1) * w] for y in range(h))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def jpeg_grey(w, h, pixels):
    tj = ctypes.CDLL("libturbojpeg.so.0")
    tj.tjInitCompress.restype = ctypes.c_void_p
    handle = tj.tjInitCompress()
    out = ctypes.POINTER(ctypes.c_ubyte)()
    size = ctypes.c_ulong(0)
    buf = (ctypes.c_ubyte * len(pixels)).from_buffer_copy(pixels)
    TJPF_GRAY, TJSAMP_GRAY = 6, 3
    if tj.tjCompress2(ctypes.c_void_p(handle), buf, w, w, h, TJPF_GRAY, ctypes.byref(out),
                      ctypes.byref(size), TJSAMP_GRAY, 75, 0) != 0:
        raise RuntimeError("tjCompress2 failed")
    data = bytes(out[:size.value])
    tj.tjFree(out)
    tj.tjDestroy(ctypes.c_void_p(handle))
    return data


def main():
    binary = sys.argv[1]
    # Configuration.
    put("config", "sim.toml", '[camera]\nsource = "sim"\npreset = "hard"\nfps = 15\n')
    put("config", "full.toml", """[camera]
source = "replay:frames"
width = 640
height = 480
fx = 812.5
fy = 810.75
cx = 319.25
cy = 241.5
distortion = [-0.12, 0.08, 0.001, -0.0005, 0.0]
max_pixels = 1000000

[detector]
family = "tag36h11"
decimate = 1.5
sigma = 0.8
max_hamming = 1

[[tags]]
id = 3
size_m = 0.05
position_m = [0.1, 0.0, -0.02]
rpy_deg = [0, 90, 0]

[[tags]]
id = 4
size_m = 0.05
position_m = [0.0, 0.1, -0.02]
R_body_tag = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]

[filter]
meas_sigma_deg = [0.3, 0.3, 0.5]
gate_sigma = 4
measurement_noise = "fixed"

[[outputs]]
kind = "udp"
format = "mavlink"
destination = "127.0.0.1:14550"

[calibration]
camera_frame = true

[realtime]
fifo_priority = 10

[liveview]
bind = "127.0.0.1"
port = 0
token = "0123456789abcdef"
header_timeout_s = 1.5
""")
    put("config", "inline.toml", 'liveview = { "token" = """\nsecret-secret""", port = 9 }\n')
    # Images.
    w, h = 16, 12
    pixels = bytes((x * 16 + y * 5) & 0xFF for y in range(h) for x in range(w))
    put("image_decode", "grey.pgm", b"P5\n# comment\n16 12\n255\n" + pixels)
    put("image_decode", "colour.ppm", b"P6\n4 2\n255\n" + bytes(range(24)))
    put("image_decode", "grey.png", png_grey(w, h, pixels))
    put("image_decode", "grey.jpg", jpeg_grey(w, h, pixels))
    # Detector: width, height, decimate index, sigma index, then pixels.
    put("detector", "tiny", bytes([15, 0, 0, 0]) + pixels)
    put("detector", "blur", bytes([63, 63, 0, 4]) + pixels)
    put("detector", "decimated", bytes([127, 40, 6, 1]) + pixels)
    # Intrinsics.
    put("intrinsics", "ros.yaml", """image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [812.5, 0, 319.25, 0, 810.75, 241.5, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.12, 0.08, 0.001, -0.0005, 0.0]
""")
    put("intrinsics", "opencv.yaml", """%YAML:1.0
---
image_width: 1280
image_height: 720
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 9.2015e+02, 0., 6.3950e+02, 0., 9.1990e+02, 3.5925e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -1.1e-01, 9.0e-02, 1.0e-03, -2.0e-03, -3.0e-02 ]
""")
    # HTTP requests.
    # The user's logs: the first byte picks the reader (0 attitude quaternions, 1 Euler
    # angles, 2 a gyro's rates, which the time-offset estimate then takes).
    put("logs", "quaternions", b"\x00t,w,x,y,z\n0.0,1,0,0,0\n0.1,0.7071068,0.7071068,0,0\n")
    put("logs", "euler", b"\x01t,roll,pitch,yaw\n0.0,1,2,3\n0.1,1.5,2,-179\n")
    rows = "".join(f"{0.01 * k - 1.0:.2f},{11.5 * math.cos(4 * (0.01 * k - 1.0)):.4f},0,"
                   f"{34.4 * math.cos(2 * (0.01 * k - 1.0)):.4f}\n" for k in range(320))
    put("logs", "rates", b"\x02t,p,q,r\n" + rows.encode())
    put("http", "status", "GET /status.json HTTP/1.1\r\nHost: x\r\n\r\n")
    put("http", "photo", "POST /api/photo HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer "
                         "fuzz-token-0123\r\nContent-Length: 7\r\n\r\noverlay")
    put("http", "events", "GET /events HTTP/1.1\r\nHost: x\r\nConnection: keep-alive\r\n\r\n")

    with tempfile.TemporaryDirectory() as tmp:
        # A calibration store with two records (intrinsics, then both): store image seed
        # (first byte odd) and the newest record's payload (first byte even) for the codec.
        store = os.path.join(tmp, "store.img")
        ros = os.path.join(CORPUS, "intrinsics", "ros.yaml")
        subprocess.run([binary, "calib", "import-intrinsics", ros, "--store", store], check=True,
                       stdout=subprocess.DEVNULL)
        record = os.path.join(tmp, "rec.toml")
        with open(record, "w") as f:
            f.write('format = "tagtruth-calibration"\nformat_version = 1\nhas_extrinsics = true\n'
                    "R_inertial_camera = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]\nrms_deg = 0.05\n"
                    'time_unix_s = 1797000000\ncamera = "sim"\ntool_version = "seed"\n')
        subprocess.run([binary, "calib", "import", record, "--store", store], check=True,
                       stdout=subprocess.DEVNULL)
        image = open(store, "rb").read()
        put("calibration_store", "two_records", b"\x01" + image)
        # The payload sits after the slot header page (256 bytes) of slot B (sector 1).
        length = struct.unpack("<I", image[4096 + 12:4096 + 16])[0]
        if 0 < length <= 1024:
            put("calibration_store", "payload", b"\x00" + image[4096 + 256:4096 + 256 + length])

        # Telemetry: three datagrams from a short run.
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.settimeout(30)
        port = s.getsockname()[1]
        cfg = os.path.join(tmp, "udp.toml")
        with open(cfg, "w") as f:
            f.write(f'[[outputs]]\nkind = "udp"\ndestination = "127.0.0.1:{port}"\n')
        proc = subprocess.Popen([binary, "run", "--config", cfg, "--frames", "40", "--no-live"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for i in range(3):
            put("telemetry", f"packet{i}", s.recv(65536))
        proc.wait()
        s.close()


if __name__ == "__main__":
    main()
