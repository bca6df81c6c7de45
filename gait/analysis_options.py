"""``AnalysisOptions``: how a cycle is sampled and the limits it is judged by."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class AnalysisOptions(BaseModel):
    """How the cycle is sampled and judged."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sample_rate_hz: float = Field(default=100.0, ge=10.0, le=20000.0, allow_inf_nan=False,
                                  description="samples per second over the cycle [Hz]")
    energy_window_s: float = Field(default=9.0, gt=0.0, le=3600.0, allow_inf_nan=False,
                                   description="time the energy is integrated over, Table 7.1 uses 9 s [s]")
    zmp_margin_threshold_m: float = Field(default=0.0, ge=-0.05, le=0.1, allow_inf_nan=False,
                                          description="the gait is stable if the multi-mass ZMP stays this far inside the support polygon [m]")
    slip_tolerance_m: float = Field(default=0.005, ge=0.0, le=0.1, allow_inf_nan=False,
                                    description="feet moving relative to each other by more than this in double support is a conflict [m]")
    min_clearance_m: float = Field(default=0.01, ge=0.0, le=0.2, allow_inf_nan=False,
                                   description="swing feet lower than this are flagged [m]")
    derivative_step_s: float = Field(default=0.01, ge=0.0, le=0.05, allow_inf_nan=False,
                                     description="time step h of the central differences for speeds and accelerations [s]; "
                                                 "each difference follows its sample's contact (a foot's speed jump at lift-off or "
                                                 "touchdown is not smeared into the ZMP and torques; the touchdown speed is checked "
                                                 "on its own), so results do not depend on the sample rate; 0: one sample; the "
                                                 "summary's derivative_step_s gives the step used")
    recommended_torque_fraction: float = Field(default=0.2, gt=0.0, le=1.0, allow_inf_nan=False,
                                               description="a joint whose torque peaks above this fraction of its stall "
                                                           "torque is flagged; ROBOTIS recommends under 1/5 for sustained motion")
    sustained_torque_s: float = Field(default=0.1, ge=0.0, le=10.0, allow_inf_nan=False,
                                      description="a joint torque over the servos' torque-speed line for longer than "
                                                  "this is sustained (joint_torque: the servo cannot do it); a shorter "
                                                  "excess is a peak (joint_torque_peak: the servo saturates and lags "
                                                  "for a moment, which a physics walk may excuse) [s]")
    min_foot_distance_m: float = Field(default=0.01, ge=0.0, le=0.1, allow_inf_nan=False,
                                       description="soles passing closer than this to each other are flagged [m]")
    max_touchdown_speed_m_s: float = Field(default=0.1, gt=0.0, le=5.0, allow_inf_nan=False,
                                           description="feet striking the ground faster than this are flagged [m/s]")
