"""polnav.imu: the datasheet model, the preset table and the filter's noise derived from it."""

from dataclasses import replace

import numpy as np
import pytest

from polnav.errors import PolnavError
from polnav.filter.imu_noise import IMU_PRESETS, ImuNoise
from polnav.imu import BMI088, ICM42688P, IMU_DATASHEETS, imu_datasheet

DEG = np.pi / 180.0
G = 9.80665


def test_one_key_spelling_and_lookup():
    assert list(IMU_DATASHEETS) == ["icm-42688-p", "bmi088"] == list(IMU_PRESETS)
    for name in ("icm-42688-p", "ICM_42688_P", "icm42688p", "ICM 42688 P"):
        assert imu_datasheet(name) is ICM42688P
    assert imu_datasheet("BMI088") is BMI088 and BMI088.filter_preset == "bmi088"
    with pytest.raises(PolnavError, match="known: icm-42688-p, bmi088"):
        imu_datasheet("mpu6000")
    with pytest.raises(PolnavError):
        imu_datasheet(None)


def test_datasheet_figures_in_si():
    assert ICM42688P.gyro_noise_density_rad_s_rthz == pytest.approx(0.0028 * DEG)
    assert ICM42688P.accel_noise_density_m_s2_rthz == pytest.approx(70e-6 * G)
    assert ICM42688P.accel_range_m_s2 == pytest.approx(16.0 * G)
    assert BMI088.gyro_turn_on_bias_rad_s == pytest.approx(1.0 * DEG)
    assert ICM42688P.gyro_sigma(400.0) == pytest.approx(0.0028 * DEG * 20.0)
    # the filter's sensitivity sigma: sqrt((s^2 + 2 c^2) / 9) to two figures
    for sheet in (ICM42688P, BMI088):
        exact = np.sqrt((sheet.gyro_scale_error**2 + 2 * sheet.gyro_cross_axis_error**2) / 9.0)
        assert sheet.gyro_sensitivity_sigma == pytest.approx(exact, rel=0.01)
    assert "ICM-42688-P" in ICM42688P.summary() and "0.0028 deg/s/sqrt(Hz)" in ICM42688P.summary()


def test_ideal_has_no_errors():
    ideal = BMI088.ideal()
    assert ideal.key == "bmi088" and ideal.name == "BMI088 (ideal)"
    assert ideal.gyro_sigma(100.0) == 0.0 and ideal.gyro_scale_error == 0.0 and ideal.gyro_sensitivity_sigma == 0.0
    assert ideal.gyro_range_rad_s == BMI088.gyro_range_rad_s


@pytest.mark.parametrize("field, value", [("gyro_noise_density_rad_s_rthz", -1.0), ("accel_range_m_s2", 0.0),
                                          ("gyro_scale_error", 0.5), ("accel_turn_on_bias_m_s2", float("nan")),
                                          ("gyro_bias_walk_rad_s_rts", True), ("gyro_cross_axis_error", "1")])
def test_bad_datasheet_figures(field, value):
    with pytest.raises(PolnavError):
        replace(ICM42688P, **{field: value})


def test_filter_noise_is_the_datasheet():
    for key, sheet in IMU_DATASHEETS.items():
        n = ImuNoise.preset(key.upper())
        assert n == ImuNoise.from_imu(sheet) == IMU_PRESETS[key]
        assert n.gyro_noise == sheet.gyro_noise_density_rad_s_rthz
        assert n.gyro_bias_walk == sheet.gyro_bias_walk_rad_s_rts
        assert n.acc_noise == sheet.accel_noise_density_m_s2_rthz
        assert n.gyro_scale_sigma == sheet.gyro_sensitivity_sigma
    with pytest.raises(PolnavError, match="unknown IMU"):
        ImuNoise.preset("nope")
    with pytest.raises(PolnavError):
        ImuNoise.from_imu("bmi088")
