<?xml version="1.0" encoding="UTF-8"?>
<additional xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/additional_file.xsd">
    <inductionLoop id="S1_0" lane="main_2_0" pos="50.00" period="120" file="NUL"/>
    <inductionLoop id="S1_1" lane="main_2_1" pos="50.00" period="120" file="NUL"/>
    <inductionLoop id="S1_2" lane="main_2_2" pos="50.00" period="120" file="NUL"/>
</additional>
