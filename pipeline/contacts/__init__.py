"""Contacts (docs/design.md section 6, "Contacts"): detection (:mod:`.detect`), the output's schedule through the
warp (:mod:`.schedule`), the IK solve (:mod:`.preserve`, over :mod:`pipeline.body.leg_ik`) and the blend and retime
steps that use them (:mod:`.apply`)."""

from pipeline.contacts.detect import ContactOptions, FootContacts, detect_contacts
from pipeline.contacts.preserve import preserve_contacts
from pipeline.contacts.schedule import ContactSchedule, merge_schedule

__all__ = ["ContactOptions", "ContactSchedule", "FootContacts", "detect_contacts", "merge_schedule",
           "preserve_contacts"]
