"""Mission interchange: QGroundControl plans, WPL files, MAVLink mission items, GeoJSON
buildings, geodetic frames and footprints, ``import``/``export``, and the inspection
generator. Each turns outside formats into scenarios (docs/missions.md), so this package
sits above ``scenarios``."""
