<?xml version="1.0"?>
<package format="2">
  <name>give_models</name>
  <version>0.1.0</version>
  <description>give-drake models: Galaxea R1-Lite (primitive geometry), table, fruits, human hand.</description>
  <maintainer email="give-drake@example.org">give-drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
