"""Digital twins: Asset Administration Shells built from the plant description, served over the AAS API v3."""

__all__: list[str] = []
