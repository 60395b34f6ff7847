#version 450
// Baltazar's eye shader: one forward pass, Lambert diffuse (ambient + directional lights), no shadows.
// Based on SAPIEN's "trivial" shader (Apache-2.0, Copyright 2025 Hillbot Inc., 2020-2024 UCSD SU Lab).
#extension GL_ARB_separate_shader_objects : enable
#extension GL_ARB_shading_language_420pack : enable

layout(set = 0, binding = 0) uniform CameraBuffer {
  mat4 viewMatrix;
  mat4 projectionMatrix;
  mat4 viewMatrixInverse;
  mat4 projectionMatrixInverse;
  float width;
  float height;
} cameraBuffer;

layout(set = 1, binding = 0) uniform ObjectTransformBuffer {
  mat4 modelMatrix;
} objectTransformBuffer;

layout(set = 1, binding = 1) uniform ObjectDataBuffer {
  uvec4 segmentation;
  float transparency;
  int shadeFlat;
} objectDataBuffer;

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec2 uv;
layout(location = 3) in vec3 tangent;
layout(location = 4) in vec3 bitangent;

layout(location = 0) out vec4 outPosition;
layout(location = 1) out vec2 outUV;
layout(location = 2) out flat uvec4 outSeg;
layout(location = 3) out vec3 outNormal;

void main() {
  outSeg = objectDataBuffer.segmentation;
  outUV = uv;
  // world-space normal (model matrices here are rigid: no non-uniform scale on the primitives' frames)
  outNormal = mat3(objectTransformBuffer.modelMatrix) * normal;
  outPosition = cameraBuffer.viewMatrix * (objectTransformBuffer.modelMatrix * vec4(position, 1));
  gl_Position = cameraBuffer.projectionMatrix * outPosition;
}
