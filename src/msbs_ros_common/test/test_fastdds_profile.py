"""The project's Fast DDS profile: well-formed XML, a lease announced well within itself."""

from xml.etree import ElementTree

from msbs_ros_common.environment import fastdds_profile_path

NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


def _seconds(root, element):
    (found,) = root.iter(f'{NS}{element}')
    return int(found.find(f'{NS}sec').text) + 1e-9 * int(found.find(f'{NS}nanosec').text)


def test_the_profile_is_well_formed_xml_for_a_strict_parser():
    # Fast DDS's own parser overlooks a double hyphen inside a comment; the benchmarks and
    # tests that read or copy the profile (ElementTree) do not
    root = ElementTree.parse(fastdds_profile_path()).getroot()
    assert root.tag == f'{NS}profiles'


def test_participants_announce_several_times_within_their_lease():
    # a participant that misses one announcement must not be dropped: the lease spans
    # several announcement periods, and the announcement keeps a joining process's wait
    # for the running ones to about a second
    root = ElementTree.parse(fastdds_profile_path()).getroot()
    lease, announcement = _seconds(root, 'leaseDuration'), _seconds(root, 'leaseAnnouncement')
    assert lease == 5.0
    assert announcement <= 1.0 and lease >= 3 * announcement
