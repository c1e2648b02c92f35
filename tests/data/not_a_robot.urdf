<?xml version="1.0"?>
<!-- Broken on purpose: well-formed XML, but the root is not <robot>. -->
<sdf version="1.6">
  <model name="box"><link name="base"/></model>
</sdf>
