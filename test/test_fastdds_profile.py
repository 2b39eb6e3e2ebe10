"""config/fastdds_discovery.xml: a Fast DDS profile that Fast DDS takes as the default one
and that shortens the participant announcement period (README, "The node at 1 kHz",
item "Start-up").

What it does to discovery is measured in the README (starts of the real node, not a
timed test); here: that the file says what the README says it does."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from attitude_predictor.resources import config_path

NS = {"dds": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
FAST_DDS_DEFAULT_ANNOUNCEMENT_S = 3.0  # leaseDuration_announcementperiod
FAST_DDS_DEFAULT_LEASE_S = 20.0


def _seconds(element: ET.Element) -> float:
    sec = element.find("dds:sec", NS)
    nanosec = element.find("dds:nanosec", NS)
    return (0.0 if sec is None else float(sec.text or 0)) + (
        0.0 if nanosec is None else float(nanosec.text or 0) * 1e-9)


def test_the_profile_is_the_default_and_announces_every_half_second() -> None:
    root = ET.parse(config_path("fastdds_discovery.xml")).getroot()
    assert root.tag == f"{{{NS['dds']}}}profiles"
    participants = root.findall("dds:participant", NS)
    assert len(participants) == 1
    participant = participants[0]
    # rmw_fastrtps applies the default profile to every participant it creates
    assert participant.get("is_default_profile") == "true"
    discovery = participant.find("dds:rtps/dds:builtin/dds:discovery_config", NS)
    assert discovery is not None
    announcement = discovery.find("dds:leaseAnnouncement", NS)
    assert announcement is not None
    assert _seconds(announcement) == 0.5 < FAST_DDS_DEFAULT_ANNOUNCEMENT_S
    # the lease is left at its default, well above the announcement period: a peer is
    # not dropped between two announcements
    lease = discovery.find("dds:leaseDuration", NS)
    lease_s = FAST_DDS_DEFAULT_LEASE_S if lease is None else _seconds(lease)
    assert lease_s >= 10 * _seconds(announcement)
