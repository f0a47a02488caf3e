<?xml version="1.0"?>
<!-- BROKEN: the robot has no links at all -->
<robot name="broken" xmlns:flexarm="urn:flexarm">
</robot>
