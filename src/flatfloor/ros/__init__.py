"""flatfloor as ROS 2 nodes over DDS, and runs recorded as ROS 2 bags.

Each component of the tracker (and the simulator, the planner, a recorder) runs as
its own process that speaks ROS 2's conventions on the wire through Eclipse Cyclone
DDS, without a ROS 2 install: ROS 2 topic names (``rt/`` prefix), ROS 2 DDS type
names and the standard message definitions. See ``docs/ros2.md``.

Parts:

- :mod:`~flatfloor.ros.typestore`, :mod:`~flatfloor.ros.msgs`: message definitions
  (rosbags' type store; Cyclone ``IdlStruct`` types with ROS 2's type names);
- :mod:`~flatfloor.ros.interfaces`: the topic table;
- :mod:`~flatfloor.ros.codec`: flatfloor's messages <-> ROS 2 messages, exactly;
- :mod:`~flatfloor.ros.dds`: settings, loopback configuration, QoS, transport;
- :mod:`~flatfloor.ros.nodes`: the nodes (sim, observer, controller, modulator,
  planner, recorder);
- :mod:`~flatfloor.ros.launch`: start a set of nodes, watch them, stop them;
- :mod:`~flatfloor.ros.bag`: ROS 2 bags (MCAP) of runs.

Needs the ``ros`` extra (``pip install flatfloor[ros]``): cyclonedds, rosbags, mcap.
"""
