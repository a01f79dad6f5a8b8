"""Closed-form physics of underwater polarization (pure functions of arrays).

Angles are degrees at every public interface, radians inside kernels.
Formulas are written once in ``jax.numpy`` (differentiable, jit-able) and
accept NumPy arrays. This package imports nothing else of the project
(the bottom of the house). Input checks shared by every module are
:mod:`physics.validate`.
Astropy (the ephemeris reference) is imported lazily, on first use.
"""

from physics.ephemeris import (SunTermsGrid, SunTimeTerms, solar_declination_deg, sun_elevation_azimuth,
                               sun_position, sun_time_terms)
from physics.ephemeris_reference import configure_astropy_offline, sun_position_astropy
from physics.fisheye import (FisheyeCamera, azimuth_from_image_phi, image_phi_from_azimuth,
                             pixel_polar)
from physics.fresnel import (fresnel_amplitudes, fresnel_reflectance, fresnel_transmittance,
                             transmission_mueller)
from physics.geodesy import (MEAN_EARTH_RADIUS_KM, WGS84_A_KM, WGS84_E2, WGS84_F, ellipse_km, geodesic_direct,
                             geodesic_distance_km, great_circle_distance_km, km_per_degree,
                             latlon_from_unit_vector, unit_vector_from_latlon)
from physics.noise import add_shot_noise, aop_shot_noise_sigma_deg
from physics.refracted_sun import refracted_sun, surface_normal
from physics.sampling import (arvo_map, icosahedron, sample_days, sample_globe, sample_latlon_box,
                              sample_spherical_triangles, spherical_triangle_area)
from physics.phase_functions import fournier_forand, fournier_forand_backscatter_fraction, henyey_greenstein
from physics.scattering import (MAX_DEPOLARIZATION, WATER_DEPOLARIZATION, particle_mueller, rayleigh_mueller,
                                water_scattering_mueller)
from physics.single_scattering import (image_circle_mask, incident_stokes, path_weight,
                                       refracted_sun_direction, single_scattering_aop_dolp,
                                       single_scattering_stokes, single_scattering_stokes_at)
from physics.snell import (N_WATER, critical_angle_deg, refract, refraction_angle_deg,
                           snells_window_half_angle_deg)
from physics.stokes import (IMX250MZR_LAYOUT, analyzers_from_stokes, aop_deg, apply_mueller, dolp,
                            mosaic_from_analyzers, rotate_stokes, split_mosaic,
                            stokes_from_analyzers)
from physics.trajectory import ARCS, Daylight, SunTrajectory, daylight, elevation_curve, sun_trajectory
from physics.time_scales import tai_minus_utc_s, ut1_minus_utc_s
from physics.utc import (SUPPORTED_UTC, VERIFIED_UTC, UnverifiedTimeWarning, format_utc, parse_utc,
                         split_days_since_j2000)
from physics.waves import cox_munk_mean_square_slope

__all__ = ["SUPPORTED_UTC", "VERIFIED_UTC", "UnverifiedTimeWarning", "cox_munk_mean_square_slope", "add_shot_noise", "aop_shot_noise_sigma_deg", "refracted_sun", "surface_normal", "SunTermsGrid",
           "SunTimeTerms", "solar_declination_deg", "sun_elevation_azimuth", "sun_position", "sun_time_terms",
           "configure_astropy_offline", "sun_position_astropy", "FisheyeCamera", "azimuth_from_image_phi",
           "image_phi_from_azimuth", "pixel_polar", "fresnel_amplitudes", "fresnel_reflectance",
           "fresnel_transmittance", "transmission_mueller", "MEAN_EARTH_RADIUS_KM", "WGS84_A_KM", "WGS84_E2",
           "WGS84_F", "ellipse_km", "geodesic_direct", "geodesic_distance_km", "great_circle_distance_km",
           "km_per_degree", "latlon_from_unit_vector", "unit_vector_from_latlon", "arvo_map", "icosahedron",
           "sample_days", "sample_globe", "sample_latlon_box", "sample_spherical_triangles",
           "spherical_triangle_area", "MAX_DEPOLARIZATION", "WATER_DEPOLARIZATION", "fournier_forand",
           "fournier_forand_backscatter_fraction", "henyey_greenstein", "particle_mueller", "rayleigh_mueller",
           "water_scattering_mueller", "image_circle_mask", "incident_stokes", "path_weight",
           "refracted_sun_direction", "single_scattering_aop_dolp", "single_scattering_stokes",
           "single_scattering_stokes_at", "N_WATER", "critical_angle_deg", "refract", "refraction_angle_deg",
           "snells_window_half_angle_deg", "IMX250MZR_LAYOUT", "analyzers_from_stokes", "aop_deg",
           "apply_mueller", "dolp", "mosaic_from_analyzers", "rotate_stokes", "split_mosaic",
           "stokes_from_analyzers", "ARCS", "Daylight", "SunTrajectory", "daylight", "elevation_curve",
           "sun_trajectory", "tai_minus_utc_s", "ut1_minus_utc_s", "format_utc", "parse_utc",
           "split_days_since_j2000"]
