"""MCAP recording: ROS 2 schemas, exact round trips, atomic writes, clear errors."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from handoverkit.errors import FileFormatError, InputError, MissingFileError
from handoverkit.recording import (
    ACCEL,
    ARRAY,
    FLOAT,
    JOINTS,
    META_RECORD,
    POINT,
    POSE,
    TEXT,
    TF,
    TWIST,
    WRENCH,
    read_topics,
    read_trial,
    schema_for,
    schema_text,
    tf_frame_names,
    write_trial,
)
from handoverkit.trial import Series, Trial

N = 200
DT = 1e-3


def unit_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def sample_trial(n: int = N) -> Trial:
    """One topic of every kind the recorder maps, random values, 1 kHz."""
    rng = np.random.default_rng(0)
    t = np.arange(n) * DT
    tr = Trial(
        meta={
            "seed": 3,
            "scenario": "r2h",
            "controller": "threshold",
            "object": "bottle",
            "robot_role": "giver",
            "object_mass_kg": 0.556,
            "limits": {"timeout_s": 10.0, "tags": ["a", "b"]},
            "n_ticks": np.int64(n),
        }
    )
    tr.set_series("/truth/object/pose", t, np.hstack([rng.normal(size=(n, 3)), unit_quats(rng, n)]))
    tr.set_series("/truth/object/twist", t, rng.normal(size=(n, 6)))
    tr.set_series("/truth/object/accel", t, rng.normal(size=(n, 6)))
    tr.set_series("/truth/giver/wrench", t, rng.normal(size=(n, 6)))
    tr.set_series("/truth/giver/contact", t, (rng.random(n) > 0.5).astype(float))
    tr.set_series("/truth/giver/object_in_hand", t, rng.normal(size=(n, 3)))
    tr.set_series("/giver/ft/wrench", t, rng.normal(size=(n, 6)))
    tr.set_series("/giver/joint/position", t, rng.normal(size=(n, 7)))
    tr.set_series("/giver/joint/effort", t, rng.normal(size=(n, 7)))
    width = rng.normal(size=n)
    width[5] = np.nan  # a sample the sensor marked bad is recorded as NaN
    tr.set_series("/giver/grip/width", t, width)
    tr.set_series("/giver/grip/finger_normal", t, rng.normal(size=(n, 2)))
    tr.set_series(
        "/giver/phase", t[[0, 50, 120, 199]], ["calibrate", "approach", "wait", "release"]
    )
    tr.set_series(
        "/receiver/ee/pose",
        t[::8],
        np.hstack([rng.normal(size=(n // 8, 3)), unit_quats(rng, n // 8)]),
    )
    tr.set_series("/receiver/signal/empty", np.zeros(0), np.zeros((0, 1)))
    return tr


def assert_same_trial(a: Trial, b: Trial) -> None:
    assert a.topics == b.topics
    for topic in a.topics:
        sa, sb = a.series(topic), b.series(topic)
        np.testing.assert_allclose(sb.t, sa.t, rtol=0, atol=1e-12, err_msg=topic)
        if isinstance(sa.values, list):
            assert sb.values == sa.values, topic
        else:
            va, vb = np.asarray(sa.values), np.asarray(sb.values)
            assert vb.shape == va.shape, topic
            np.testing.assert_array_equal(vb, va, err_msg=topic)  # bit-exact, NaN included


@pytest.mark.parametrize(
    ("topic", "width", "text", "schema"),
    [
        ("/giver/phase", 1, True, TEXT),
        ("/truth/object/pose", 7, False, POSE),
        ("/giver/cmd/twist", 6, False, TWIST),
        ("/truth/object/accel", 6, False, ACCEL),
        ("/receiver/ft/wrench", 6, False, WRENCH),
        ("/giver/joint/position", 7, False, JOINTS),
        ("/giver/joint/effort", 9, False, JOINTS),
        ("/giver/step_us", 1, False, FLOAT),
        ("/truth/giver/object_in_hand", 3, False, POINT),
        ("/giver/grip/finger_normal", 2, False, ARRAY),
        ("/weird/pose", 3, False, POINT),
        ("/weird/wrench", 5, False, ARRAY),
    ],
)
def test_schema_table(topic: str, width: int, text: bool, schema: str) -> None:
    assert schema_for(topic, width, text=text) == schema


def test_schema_text_is_concatenated_ros2msg() -> None:
    text = schema_text(POSE)
    sections = text.split("=" * 80 + "\n")
    assert sections[0] == "std_msgs/Header header\nPose pose\n"
    names = {s.splitlines()[0] for s in sections[1:]}
    assert names == {
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: geometry_msgs/Pose",
        "MSG: geometry_msgs/Point",
        "MSG: geometry_msgs/Quaternion",
    }
    assert "MSG: std_msgs/MultiArrayDimension" in schema_text(ARRAY)
    with pytest.raises(InputError, match="unknown message type"):
        schema_text("nav_msgs/Odometry")


@pytest.mark.parametrize("cdr", ["numpy", "mcap_ros2"])
def test_round_trip_is_exact(tmp_path: Path, cdr: str) -> None:
    tr = sample_trial()
    path = write_trial(tr, tmp_path / "trial.mcap", cdr=cdr)
    back = read_trial(path)
    assert_same_trial(tr, back)
    assert back.meta["limits"] == {"timeout_s": 10.0, "tags": ["a", "b"]}
    assert back.meta["n_ticks"] == N
    assert back.meta["object_mass_kg"] == 0.556
    assert back.series("/receiver/signal/empty").values.shape == (0, 1)


def test_both_encoders_write_identical_messages(tmp_path: Path) -> None:
    tr = sample_trial()
    paths = {
        cdr: write_trial(tr, tmp_path / f"{cdr}.mcap", cdr=cdr) for cdr in ("numpy", "mcap_ros2")
    }
    streams = {}
    for cdr, path in paths.items():
        with open(path, "rb") as fh:
            streams[cdr] = [
                (ch.topic, sc.name, sc.data, m.log_time, m.publish_time, m.data)
                for sc, ch, m in make_reader(fh).iter_messages(log_time_order=True)
            ]
    trial_msgs = [m for m in streams["numpy"] if m[0] not in ("/tf", "/tf_static")]
    assert len(trial_msgs) == sum(len(tr.series(tp)) for tp in tr.topics)
    assert {m[0] for m in streams["numpy"]} - {m[0] for m in trial_msgs} == {"/tf", "/tf_static"}
    assert streams["numpy"] == streams["mcap_ros2"]  # the tf messages too


def test_both_decoders_read_identical_arrays(tmp_path: Path) -> None:
    path = write_trial(sample_trial(), tmp_path / "t.mcap")
    fast, ref = read_topics(path, cdr="numpy"), read_topics(path, cdr="mcap_ros2")
    assert fast.keys() == ref.keys()
    for topic in fast:
        np.testing.assert_array_equal(fast[topic].t, ref[topic].t)
        if isinstance(fast[topic].values, list):
            assert fast[topic].values == ref[topic].values
        else:
            np.testing.assert_array_equal(fast[topic].values, ref[topic].values)


def test_messages_are_real_ros2_on_the_wire(tmp_path: Path) -> None:
    """Decode with mcap_ros2 alone: ROS quaternion order, stamps, frame ids, joint names."""
    tr = sample_trial()
    path = write_trial(
        tr, tmp_path / "t.mcap", joint_names={"giver": [f"panda_joint{i}" for i in range(1, 8)]}
    )
    first: dict[str, object] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        for schema, channel, message, msg in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            assert channel.metadata["offered_qos_profiles"] == "[]"
            first.setdefault(channel.topic, (message, msg, schema.name))
        meta_names = [m.name for m in reader.iter_metadata()]
    assert META_RECORD in meta_names

    message, pose_msg, name = first["/truth/object/pose"]
    assert name == "geometry_msgs/msg/PoseStamped"
    assert first["/giver/joint/effort"][2] == "sensor_msgs/msg/JointState"
    assert first["/giver/phase"][2] == "std_msgs/msg/String"
    pose = tr.values("/truth/object/pose")[0]
    q = pose_msg.pose.orientation
    assert [q.x, q.y, q.z, q.w] == pose[[4, 5, 6, 3]].tolist()
    assert pose_msg.header.frame_id == "world"

    message, wrench_msg, _ = first["/giver/ft/wrench"]
    assert wrench_msg.header.frame_id == "giver_ft_sensor"
    assert wrench_msg.wrench.torque.z == tr.values("/giver/ft/wrench")[0, 5]

    message, point_msg, _ = first["/truth/giver/object_in_hand"]
    assert point_msg.header.frame_id == "giver_hand"

    message, joint_msg, _ = first["/giver/joint/effort"]
    assert list(joint_msg.name) == [f"panda_joint{i}" for i in range(1, 8)]
    assert len(joint_msg.position) == 0 and len(joint_msg.effort) == 7

    # Stamps: the 137th tick is at 0.137 s = 0 s + 137_000_000 ns.
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, _, message, msg in reader.iter_decoded_messages(topics=["/truth/object/twist"]):
            if message.log_time == 137_000_000:
                assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 137_000_000)
                break
        else:
            pytest.fail("no message at 0.137 s")


def test_stamps_above_one_second_split_into_sec_and_nanosec(tmp_path: Path) -> None:
    tr = Trial()
    tr.set_series("/giver/cmd/twist", [0.5, 2.25, 1234.000001], np.ones((3, 6)))
    path = write_trial(tr, tmp_path / "t.mcap")
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        stamps = [
            (m.header.stamp.sec, m.header.stamp.nanosec) for *_, m in reader.iter_decoded_messages()
        ]
    assert stamps == [(0, 500_000_000), (2, 250_000_000), (1234, 1_000)]
    np.testing.assert_allclose(
        read_topics(path)["/giver/cmd/twist"].t, [0.5, 2.25, 1234.000001], atol=1e-12
    )


def test_frame_ids_override(tmp_path: Path) -> None:
    tr = sample_trial()
    path = write_trial(tr, tmp_path / "t.mcap", frame_ids={"/truth/object/pose": "map"})
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        _, _, _, msg = next(iter(reader.iter_decoded_messages(topics=["/truth/object/pose"])))
    assert msg.header.frame_id == "map"
    assert_same_trial(tr, read_trial(path))  # the fast reader adapts to the frame id's length


def test_read_topics_subset(tmp_path: Path) -> None:
    path = write_trial(sample_trial(), tmp_path / "t.mcap")
    got = read_topics(path, ["/giver/joint/position", "/giver/phase"])
    assert sorted(got) == ["/giver/joint/position", "/giver/phase"]
    assert got["/giver/joint/position"].values.shape == (N, 7)
    assert got["/giver/phase"].values == ["calibrate", "approach", "wait", "release"]
    with pytest.raises(InputError, match="no topic"):
        read_topics(path, ["/nope"])


def test_interrupted_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mcap.writer

    tr = sample_trial()
    target = tmp_path / "trial.mcap"
    calls = {"n": 0}
    original = mcap.writer.Writer.add_message

    def failing(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 500:
            raise KeyboardInterrupt("simulated interruption")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(mcap.writer.Writer, "add_message", failing)
    with pytest.raises(KeyboardInterrupt):
        write_trial(tr, target)
    assert calls["n"] > 500  # it did fail midway
    assert list(tmp_path.iterdir()) == []

    # An existing file is left untouched by a failed rewrite.
    monkeypatch.setattr(mcap.writer.Writer, "add_message", original)
    write_trial(tr, target)
    before = target.read_bytes()
    calls["n"] = 0
    monkeypatch.setattr(mcap.writer.Writer, "add_message", failing)
    with pytest.raises(KeyboardInterrupt):
        write_trial(sample_trial(), target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["trial.mcap"]


def test_write_errors(tmp_path: Path) -> None:
    tr = sample_trial()
    with pytest.raises(MissingFileError, match="does not exist"):
        write_trial(tr, tmp_path / "no" / "such" / "t.mcap")
    bad = Trial()
    bad.set_series("/giver/step_us", [-0.001, 0.0], [1.0, 2.0])
    with pytest.raises(InputError, match="stamps >= 0"):
        write_trial(bad, tmp_path / "t.mcap")
    bad.set_series("/giver/step_us", [np.nan, 0.0], [1.0, 2.0])
    with pytest.raises(InputError, match="non-finite"):
        write_trial(bad, tmp_path / "t.mcap")
    with pytest.raises(InputError, match="joint_names"):
        write_trial(tr, tmp_path / "t.mcap", joint_names={"giver": ["j1", "j2"]})
    bad = Trial()
    with pytest.raises(InputError, match="3 stamps but 2 values"):
        bad.set_series("/giver/phase", [0.0, 0.1, 0.2], ["a", "b"])  # text lengths are checked
    bad._cache["/giver/phase"] = Series(t=np.array([0.0, 0.1, 0.2]), values=["a", "b"])
    bad._t["/giver/phase"] = []
    with pytest.raises(InputError, match="one per stamp"):  # and the writer checks again
        write_trial(bad, tmp_path / "t.mcap")
    with pytest.raises(InputError, match="cdr"):
        write_trial(tr, tmp_path / "t.mcap", cdr="fast")  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_read_errors(tmp_path: Path) -> None:
    with pytest.raises(MissingFileError, match="no such file"):
        read_trial(tmp_path / "missing.mcap")
    not_mcap = tmp_path / "notes.txt"
    not_mcap.write_text("hello, this is not a recording\n")
    with pytest.raises(FileFormatError, match="not an MCAP file"):
        read_trial(not_mcap)
    with pytest.raises(FileFormatError, match="folder"):
        read_trial(tmp_path)
    good = write_trial(sample_trial(), tmp_path / "t.mcap")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(good.read_bytes()[: os.path.getsize(good) // 2])
    with pytest.raises(FileFormatError):
        read_trial(truncated)


def test_full_rate_trial_round_trip(tmp_path: Path) -> None:
    """One second at 1 kHz, every tick kept: ~10 topics x 1000 messages."""
    tr = sample_trial(n=1000)
    path = write_trial(tr, tmp_path / "t.mcap")
    assert_same_trial(tr, read_trial(path))


def test_empty_trial_round_trip(tmp_path: Path) -> None:
    back = read_trial(write_trial(Trial(meta={"seed": 1}), tmp_path / "empty.mcap"))
    assert back.topics == [] and back.meta == {"seed": 1}


def test_reads_other_tools_files(tmp_path: Path) -> None:
    """A file from another ROS 2 tool: varying frame ids, no handoverkit records, a foreign type."""
    from mcap_ros2.writer import Writer as Ros2Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as fh:
        writer = Ros2Writer(fh)
        wrench = writer.register_msgdef(WRENCH, schema_text(WRENCH))
        odom = writer.register_msgdef("my_msgs/Odd", "float64 q\n")
        for i, frame in enumerate(["a", "longer_frame", "b"]):
            stamp = {"sec": i, "nanosec": 0}
            body = {
                "force": {"x": float(i), "y": 0.0, "z": 0.0},
                "torque": {"x": 0.0, "y": 0.0, "z": 1.0},
            }
            msg = {"header": {"stamp": stamp, "frame_id": frame}, "wrench": body}
            writer.write_message("/ft", wrench, msg, log_time=i * 10**9)
            writer.write_message("/odd", odom, {"q": 1.0}, log_time=i * 10**9)
        writer.finish()
    with pytest.warns(UserWarning, match="skipping topic '/odd'"):
        got = read_topics(path)
    assert list(got) == ["/ft"]
    np.testing.assert_array_equal(got["/ft"].t, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(got["/ft"].values[:, [0, 5]], [[0, 1], [1, 1], [2, 1]])
    with pytest.raises(FileFormatError, match="unsupported schema"):
        read_topics(path, ["/odd"])
    with pytest.warns(UserWarning, match="skipping"):
        assert read_trial(path).meta == {}


# --------------------------------------------------------------------------- /tf

PARTIES = {
    "giver": {"body": "robot", "kind": "robot", "name": "threshold"},
    "receiver": {"body": "human", "kind": "human", "name": "nominal"},
}
S45 = float(np.sin(np.pi / 4))


def hands_trial(duration_s: float = 2.0, meta: dict | None = None) -> Trial:
    """Both hands and the object at 1 kHz; the giver's hand turned 90 deg about y.

    Each pose's x is the sample time, so a message's values say which tick it holds.
    """
    t = np.arange(round(duration_s / DT)) * DT
    n = len(t)
    tr = Trial(meta={"parties": PARTIES} if meta is None else meta)
    about_y = np.tile([S45, 0.0, S45, 0.0], (n, 1))  # (w, x, y, z): 90 deg about y
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    tr.set_series("/giver/ee/pose", t, np.column_stack([t, np.zeros(n), np.ones(n), about_y]))
    tr.set_series(
        "/receiver/ee/pose", t, np.column_stack([t, np.full(n, 0.6), np.ones(n), identity])
    )
    tr.set_series(
        "/truth/object/pose", t, np.column_stack([t, np.full(n, 0.3), np.ones(n), identity])
    )
    tr.set_series("/giver/grip/width", t, np.full(n, 0.05))
    return tr


def decoded(path: Path, topic: str) -> list[tuple[int, object, str]]:
    """(log time ns, decoded message, schema name) of each message of ``topic``."""
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [
            (message.log_time, msg, schema.name)
            for schema, _, message, msg in reader.iter_decoded_messages(topics=[topic])
        ]


def test_tf_has_one_transform_per_frame_at_the_given_rate(tmp_path: Path) -> None:
    tr = hands_trial(2.0)
    path = write_trial(tr, tmp_path / "t.mcap", tf_rate_hz=50.0)
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    (channel,) = [c for c in summary.channels.values() if c.topic == "/tf"]
    schema = summary.schemas[channel.schema_id]
    assert (schema.name, schema.encoding) == ("tf2_msgs/msg/TFMessage", "ros2msg")
    assert schema.data.decode() == schema_text(TF)
    assert schema.data.decode().startswith("geometry_msgs/TransformStamped[] transforms\n")

    msgs = decoded(path, "/tf")
    assert len(msgs) == 100  # 2 s at 50 Hz: 0, 0.02, ..., 1.98 s
    times = np.array([t for t, _, _ in msgs])
    np.testing.assert_array_equal(times, np.arange(100) * 20_000_000)
    for t_ns, msg, name in msgs:
        assert name == "tf2_msgs/msg/TFMessage"
        assert [tf.child_frame_id for tf in msg.transforms] == [
            "robot/hand",
            "human/hand",
            "object",
        ]
        for tf in msg.transforms:
            assert tf.header.frame_id == "world"
            assert (tf.header.stamp.sec, tf.header.stamp.nanosec) == divmod(t_ns, 10**9)
            # The pose sampled at the message's own tick (x is the sample time).
            assert tf.transform.translation.x == pytest.approx(t_ns / 1e9, abs=1e-12)
    receiver = msgs[7][1].transforms[1].transform.translation
    assert (receiver.y, receiver.z) == (0.6, 1.0)
    assert tf_frame_names(tr.meta) == {
        "/giver/ee/pose": "robot/hand",
        "/receiver/ee/pose": "human/hand",
        "/truth/object/pose": "object",
    }


def test_tf_converts_quaternions_to_ros_order(tmp_path: Path) -> None:
    """The giver's hand turned 90 deg about y: Trial (w,x,y,z) = (c45, 0, s45, 0)."""
    path = write_trial(hands_trial(0.1), tmp_path / "t.mcap", tf_rate_hz=100.0)
    for _, msg, _ in decoded(path, "/tf"):
        hand, _, obj = msg.transforms
        q = hand.transform.rotation
        np.testing.assert_allclose([q.x, q.y, q.z, q.w], [0.0, S45, 0.0, S45], atol=1e-15)
        assert q.y == pytest.approx(np.sin(np.pi / 4)) and q.w == pytest.approx(np.cos(np.pi / 4))
        q = obj.transform.rotation
        assert [q.x, q.y, q.z, q.w] == [0.0, 0.0, 0.0, 1.0]


def test_tf_holds_the_latest_sample_of_a_slower_topic(tmp_path: Path) -> None:
    """Sources at different rates: each message holds the latest sample at or before it."""
    tr = hands_trial(0.5)
    t_slow = np.arange(0.004, 0.5, 0.007)  # 7 ms samples, first at 4 ms
    poses = np.column_stack(
        [t_slow, np.zeros((len(t_slow), 2)), np.tile([1, 0, 0, 0], (len(t_slow), 1))]
    )
    tr.set_series("/receiver/ee/pose", t_slow, poses)
    msgs = decoded(write_trial(tr, tmp_path / "t.mcap", tf_rate_hz=100.0), "/tf")
    times = np.array([t for t, _, _ in msgs])
    assert times[0] == 4_000_000  # the first time every frame has a sample
    np.testing.assert_array_equal(np.diff(times), 10_000_000)
    assert times[-1] <= 499_000_000
    for t_ns, msg, _ in msgs:
        held = t_slow[np.searchsorted(np.round(t_slow * 1e9), t_ns, side="right") - 1]
        assert msg.transforms[1].transform.translation.x == held
        assert msg.transforms[0].transform.translation.x == pytest.approx(t_ns / 1e9)


@pytest.mark.parametrize(
    "meta",
    [
        {},
        {"parties": {"giver": {"body": "robot"}}},  # no receiver
        {"parties": {"giver": {"body": "arm"}, "receiver": {"body": "arm"}}},  # not distinct
        {"parties": {"giver": {"body": "/robot"}, "receiver": {"body": "human"}}},  # bad name
    ],
)
def test_tf_frames_fall_back_to_roles(tmp_path: Path, meta: dict) -> None:
    tr = hands_trial(0.05, meta=meta)
    _, msg, _ = decoded(write_trial(tr, tmp_path / "t.mcap"), "/tf")[0]
    names = [tf.child_frame_id for tf in msg.transforms]
    assert names == ["giver/hand", "receiver/hand", "object"]
    assert not any(n.startswith("/") for n in names)


def test_tf_leaves_out_missing_frames(tmp_path: Path) -> None:
    tr = hands_trial(0.05)
    tr.remove("/receiver/ee/pose")
    _, msg, _ = decoded(write_trial(tr, tmp_path / "t.mcap"), "/tf")[0]
    assert [tf.child_frame_id for tf in msg.transforms] == ["robot/hand", "object"]
    no_poses = Trial()
    no_poses.set_series("/giver/step_us", [0.0, 0.001], [1.0, 2.0])
    with open(write_trial(no_poses, tmp_path / "n.mcap"), "rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert topics == {"/giver/step_us"}


def test_tf_static_aliases_hands_and_places_robot_bases(tmp_path: Path) -> None:
    parties = {
        "giver": {**PARTIES["giver"], "base": [0.1, 0.2, 0.45, S45, 0, 0, S45]},
        "receiver": PARTIES["receiver"],
    }
    tr = hands_trial(0.2, meta={"parties": parties})
    path = write_trial(tr, tmp_path / "t.mcap", tf_rate_hz=50.0)
    ((t_ns, msg, name),) = decoded(path, "/tf_static")
    assert name == "tf2_msgs/msg/TFMessage" and t_ns == 0
    got = {(tf.header.frame_id, tf.child_frame_id): tf.transform for tf in msg.transforms}
    assert set(got) == {
        ("robot/hand", "giver_hand"),  # the frame of /truth/giver/object_in_hand
        ("human/hand", "receiver_hand"),
        ("world", "robot/base"),
    }
    base = got["world", "robot/base"]
    assert [base.translation.x, base.translation.y, base.translation.z] == [0.1, 0.2, 0.45]
    assert [base.rotation.x, base.rotation.y, base.rotation.z, base.rotation.w] == [0, 0, S45, S45]
    alias = got["robot/hand", "giver_hand"]
    assert [alias.rotation.x, alias.rotation.y, alias.rotation.z, alias.rotation.w] == [0, 0, 0, 1]
    assert alias.translation.x == alias.translation.y == alias.translation.z == 0.0

    # r2r: both bases; a party without a base pose (or a bad one) gets none.
    parties = {
        "giver": {"body": "right", "kind": "robot", "base": [0.25, 0, 0.45, 1, 0, 0, 0]},
        "receiver": {"body": "left", "kind": "robot", "base": [-0.25, 0, 0.45, 1, 0, 0, 0]},
    }
    tr = hands_trial(0.05, meta={"parties": parties})
    ((_, msg, _),) = decoded(write_trial(tr, tmp_path / "r2r.mcap"), "/tf_static")
    bases = {
        tf.child_frame_id: tf.transform.translation.x
        for tf in msg.transforms
        if tf.header.frame_id == "world"
    }
    assert bases == {"right/base": 0.25, "left/base": -0.25}
    parties = {**parties, "giver": {"body": "right", "kind": "robot", "base": "not a pose"}}
    tr = hands_trial(0.05, meta={"parties": parties})
    ((_, msg, _),) = decoded(write_trial(tr, tmp_path / "c.mcap"), "/tf_static")
    assert [tf.child_frame_id for tf in msg.transforms if tf.header.frame_id == "world"] == [
        "left/base"
    ]


@pytest.mark.parametrize("cdr", ["numpy", "mcap_ros2"])
def test_tf_is_not_read_back_into_the_trial(tmp_path: Path, cdr: str) -> None:
    import warnings

    tr = hands_trial(0.3)
    path = write_trial(tr, tmp_path / "t.mcap", cdr=cdr)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # skipping /tf is silent
        back = read_trial(path, cdr=cdr)
        assert sorted(read_topics(path, cdr=cdr)) == tr.topics
    assert_same_trial(tr, back)
    assert back.meta == {"parties": PARTIES}
    with pytest.raises(FileFormatError, match="view of the pose"):
        read_topics(path, ["/tf"])
    # Read, then write again: the same tf messages, byte for byte.
    again = write_trial(back, tmp_path / "again.mcap", cdr=cdr)
    raw = {}
    for name, file in (("first", path), ("again", again)):
        with open(file, "rb") as fh:
            raw[name] = [
                (ch.topic, m.log_time, m.data)
                for _, ch, m in make_reader(fh).iter_messages(topics=["/tf", "/tf_static"])
            ]
    assert len(raw["first"]) == 31 and raw["again"] == raw["first"]  # 30 /tf + 1 /tf_static


def test_tf_rate_checks_and_switch_off(tmp_path: Path) -> None:
    tr = hands_trial(0.05)
    for bad in (0.0, -50.0, float("nan"), float("inf"), 2e9):
        with pytest.raises(InputError, match="tf_rate_hz"):
            write_trial(tr, tmp_path / "t.mcap", tf_rate_hz=bad)
    assert list(tmp_path.iterdir()) == []
    path = write_trial(tr, tmp_path / "t.mcap", tf_rate_hz=None)
    with open(path, "rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert topics == set(tr.topics)
    # A trial topic named /tf would be shadowed: refused unless tf is off.
    tr.set_series("/tf", [0.0], [1.0])
    with pytest.raises(InputError, match="'/tf'"):
        write_trial(tr, tmp_path / "clash.mcap")
    assert_same_trial(tr, read_trial(write_trial(tr, tmp_path / "own.mcap", tf_rate_hz=None)))
