"""The vehicle's interface: the contract that the flight code and every simulator of it share.

Channel layout (:mod:`.channels`), frames and constants (:mod:`.frames`), the airframe file schema,
loader and configuration hash (:mod:`.airframe`, section polars :mod:`.polar`), the standard atmosphere
of the air-data sensors (:mod:`.atmosphere`), the controller file format (:mod:`.controller_file`), the
MAVLink dialect (:mod:`.mavlink`) and the SITL link that carries it (:mod:`.link`), atomic file writes
(:mod:`.atomic`). It imports nothing else of the project.
"""
