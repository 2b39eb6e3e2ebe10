"""ROS 2 adapters: message conversions and the nodes (thin layers over ``core``)."""

__all__: list[str] = []
