"""Demonstration bags: MCAP files of `demo_planner_msgs/msg/DemoFrame`, read and written without ROS.

The files are what `ros2 bag record -s mcap` would produce for the same topics (profile `ros2`,
`ros2msg` schema with the full concatenated definition, `cdr` messages), so `ros2 bag play` can
replay them and the planner can read a live recording. Reading scans the records in file order and
never needs the summary or footer: a bag cut short by a crashed recorder still yields the frames
that precede the damage (with a warning).

`DemoFrameData` is the ROS-free form of one frame; the frame <-> `Demonstration` conversions here
are shared by the bag reader and the ROS layer's topic buffer.

One concept per module: `layout` (topics, metadata records, BagError), `frames` (DemoFrameData and
its conversions), `schema` (the message definition text), `writer` and `reader`.
"""

from demo_planner_ros.demonstration.mcap_io.frames import (
    DemoFrameData,
    demonstration_to_frames,
    frames_to_demonstration,
)
from demo_planner_ros.demonstration.mcap_io.layout import (
    DEFAULT_CHUNK_SIZE,
    DEMO_FRAME_TYPE,
    FRAMES_TOPIC,
    GROUND_TRUTH_TOPIC,
    LAYOUT_METADATA_NAME,
    METADATA_NAME,
    BagError,
)
from demo_planner_ros.demonstration.mcap_io.reader import BagContents, read_demonstration_bag
from demo_planner_ros.demonstration.mcap_io.schema import full_message_definition
from demo_planner_ros.demonstration.mcap_io.writer import write_demonstration_bag
