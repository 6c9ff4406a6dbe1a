<?xml version="1.0"?>
<package format="2">
  <name>scooter_drake</name>
  <version>0.1.0</version>
  <description>SDFormat models, tyre property files and parameter sets of scooter-drake.
  Loaded as package://scooter_drake/NAME after a pip install.</description>
  <maintainer email="scooter-drake@example.invalid">scooter-drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
