"""The ROS-free contract every node and file shares: topic names, types, QoS,
stamps, joint order (``topics``), and the CDR bytes of the loop messages (``cdr``)."""
