<!-- A bitmap-textured floor (textures/tiles.png, relative to this file), a rough gold sphere, a diffuse
     block and a back wall; relume's light plane goes above (plane=auto). -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="6"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 1.2, 3.3" target="0, 0.35, 0" up="0, 1, 0"/>
        </transform>
        <film type="hdrfilm">
            <integer name="width" value="320"/>
            <integer name="height" value="240"/>
        </film>
    </sensor>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="1.3"/></transform>
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance">
                <string name="filename" value="textures/tiles.png"/>
                <string name="filter_type" value="nearest"/>
            </texture>
        </bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale x="1.3" y="0.8" z="1"/><translate x="0" y="0.8" z="-1.3"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.55"/></bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="-0.35" y="0.35" z="0.05"/>
        <float name="radius" value="0.35"/>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <float name="alpha" value="0.15"/>
        </bsdf>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale value="0.22"/><rotate y="1" angle="30"/><translate x="0.5" y="0.22" z="-0.3"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.35, 0.7"/></bsdf>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.2, 0.2, 0.2"/></emitter>
</scene>
